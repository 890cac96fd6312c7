"""The inverse-dynamics solution is physically consistent: dynamics, contacts, limits."""

import numpy as np
import pinocchio as pin
import pytest
from core_models import humanoid_scene, panda, panda_q

from wbc import PointContact, SurfaceModel, WholeBodyController
from wbc.models.humanoid import foot_contacts
from wbc.tasks import ComTask, FrameTask, PostureTask


def _standing_controller(model: SurfaceModel):
    scene = humanoid_scene()
    robot = scene.robot
    ctrl = WholeBodyController(robot)
    for contact in foot_contacts(scene, model=model, mu=0.7, min_normal_force=1.0):
        ctrl.add_contact(contact)
    com = ComTask(kp=50.0)
    ctrl.add_task(com)
    post = PostureTask("posture", robot, kp=20.0, weight=1e-2)
    ctrl.add_task(post)
    for side in ("left", "right"):
        t = FrameTask.position(f"{side}_hand", scene.frames[f"{side}_hand"], kp=30.0, weight=0.1)
        ctrl.add_task(t)
    q0 = scene.params["q_stand"].copy()
    post.set_target(q0[robot.actuated_q])
    ctrl.state.update(q0, np.zeros(robot.nv))
    com.set_target(ctrl.state.com + np.array([0.02, 0.01, -0.03]))
    for side in ("left", "right"):
        task = ctrl.tasks[f"{side}_hand"][0]
        task.set_position_target(
            ctrl.state.position(scene.frames[f"{side}_hand"]) + [0.05, 0, 0.05]
        )
    return scene, ctrl


def _random_state(scene, rng):
    robot = scene.robot
    q = scene.params["q_stand"].copy()
    q[robot.actuated_q] += rng.uniform(-0.05, 0.05, robot.na)
    v = rng.normal(scale=0.1, size=robot.nv)
    return q, v


@pytest.mark.parametrize("surface", [SurfaceModel.CORNERS, SurfaceModel.WRENCH])
def test_floating_base_solution_satisfies_dynamics_contacts_and_limits(surface):
    scene, ctrl = _standing_controller(surface)
    robot, model = scene.robot, scene.robot.model
    data = model.createData()
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, v = _random_state(scene, rng)
        res = ctrl.solve(q, v)
        assert res.found, res.status
        qdd = res.qdd
        # independent recomputation of the dynamics with Pinocchio
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(model, data, q, v)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        gen_contact = np.zeros(robot.nv)
        for c in ctrl.contacts.values():
            fid = model.getFrameId(c.frame)
            f = res.forces[c.name]
            if surface is SurfaceModel.WRENCH:
                J = pin.getFrameJacobian(model, data, fid, pin.LOCAL)
                gen_contact += J.T @ f
            else:
                J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
                R = data.oMf[fid].rotation
                for i, corner in enumerate(c.corners_local):
                    r = R @ corner
                    Jp = J[:3] - pin.skew(r) @ J[3:]
                    gen_contact += Jp.T @ f[3 * i : 3 * i + 3]
        tau_full = np.zeros(robot.nv)
        tau_full[robot.actuated_v] = res.tau
        residual = M @ qdd + h - tau_full - gen_contact
        assert np.max(np.abs(residual)) < 1e-8 * max(1.0, np.max(np.abs(h)))
        # torque limits
        assert np.all(np.abs(res.tau) <= robot.effort_limit + 1e-6)
        # friction cone (the pyramid is inscribed, so the cone must hold) and unilaterality
        for c in ctrl.contacts.values():
            f = res.forces[c.name]
            if surface is SurfaceModel.WRENCH:
                assert f[2] >= c.min_normal_force - 1e-7
                assert np.hypot(f[0], f[1]) <= c.mu * f[2] + 1e-7
                assert abs(f[3]) <= c.half_width * f[2] + 1e-7
                assert abs(f[4]) <= c.half_length * f[2] + 1e-7
            else:
                n = data.oMf[model.getFrameId(c.frame)].rotation[:, 2]
                for fi in f.reshape(4, 3):
                    fn = fi @ n
                    assert fn >= c.min_normal_force - 1e-7
                    assert np.linalg.norm(fi - fn * n) <= c.mu * fn + 1e-7
        # contact accelerations are zero: the sole frames do not accelerate
        pin.forwardKinematics(model, data, q, v, qdd)
        pin.updateFramePlacements(model, data)
        for c in ctrl.contacts.values():
            fid = model.getFrameId(c.frame)
            acc = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            assert np.max(np.abs(acc.vector)) < 1e-6


def test_fixed_base_point_contact_dynamics():
    robot = panda()
    ctrl = WholeBodyController(robot)
    ctrl.add_contact(PointContact("wall", "panda_hand_tcp", normal=(-1.0, 0.0, 0.0), mu=0.5))
    post = PostureTask("posture", robot, kp=10.0)
    ctrl.add_task(post)
    rng = np.random.default_rng(1)
    model = robot.model
    data = model.createData()
    for _ in range(5):
        q, v = panda_q(rng), rng.normal(scale=0.2, size=7)
        res = ctrl.solve(q, v)
        assert res.found, res.status
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(
            model, data, model.getFrameId("panda_hand_tcp"), pin.LOCAL_WORLD_ALIGNED
        )[:3]
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(model, data, q, v)
        lam = res.forces["wall"]
        assert np.max(np.abs(M @ res.qdd + h - res.tau - J.T @ lam)) < 1e-8
        assert lam[0] <= 1e-9  # the wall only pushes along -x
        pin.forwardKinematics(model, data, q, v, res.qdd)
        acc = pin.getFrameClassicalAcceleration(
            model, data, model.getFrameId("panda_hand_tcp"), pin.LOCAL_WORLD_ALIGNED
        )
        assert np.max(np.abs(acc.linear)) < 1e-6


def test_joint_limits_hold_in_closed_loop():
    """A posture target beyond a limit: the joint approaches the limit and never crosses it."""
    robot = panda()
    ctrl = WholeBodyController(robot, dt=1e-3)
    post = PostureTask("posture", robot, kp=400.0)
    ctrl.add_task(post)
    q = panda_q()
    v = np.zeros(7)
    target = q.copy()
    i4 = robot.joint_names.index("panda_joint4")
    upper = robot.position_upper[i4]
    target[i4] = upper + 0.5  # beyond the limit
    post.set_target(target)
    worst = -np.inf
    for k in range(1500):
        res = ctrl.solve(q, v, k * 1e-3)
        assert res.found, res.status
        v = v + res.qdd * 1e-3
        q = pin.integrate(robot.model, q, v * 1e-3)
        worst = max(worst, q[i4] - upper)
    assert worst <= 1e-9
    assert q[i4] > upper - 0.02  # it got there


def test_torque_limits_hold_under_aggressive_task():
    robot = panda()
    ctrl = WholeBodyController(robot)
    task = FrameTask("hand", "panda_hand_tcp", kp=1e5)
    ctrl.add_task(task)
    ctrl.add_task(PostureTask("posture", robot, kp=1.0, weight=1e-3), level=2)
    q = panda_q()
    ctrl.state.update(q, np.zeros(7))
    target = ctrl.state.placement("panda_hand_tcp").copy()
    target.translation += np.array([0.3, 0.2, -0.2])
    task.set_target(target)
    res = ctrl.solve(q, np.zeros(7))
    assert res.found
    limit = robot.effort_limit
    assert np.all(np.abs(res.tau) <= limit + 1e-6)
    assert np.any(np.abs(res.tau) > 0.999 * limit)  # some limit is active
