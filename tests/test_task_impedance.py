"""CartesianImpedanceTask and HybridForcePositionTask on the Panda.

* the realised end-effector acceleration is ``Λ⁻¹ F + J̇ v`` (F, Λ, J̇v recomputed here with
  Pinocchio and :func:`wbc.impedance.critical_damping`);
* closed loop with Pinocchio's forward dynamics (``pin.aba``) as the plant, and with the
  MuJoCo Panda scene: converges to the target without overshoot;
* the torque is continuous in the stiffness;
* hybrid: a force axis gives ``f* − d_f ẋ`` when the measured force equals the target, the
  position axes are those of the impedance law, in world or rotated task axes.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers_models import PANDA_READY, frame_terms, panda, simulate

from wbc import Formulation, InvalidInput, InvalidShape, StructureError, WholeBodyController
from wbc.impedance import CartesianImpedance, critical_damping
from wbc.tasks import CartesianImpedanceTask, HybridForcePositionTask, PostureTask

HAND = "panda_hand_tcp"
STIFFNESS = np.array([500.0, 600.0, 400.0, 30.0, 40.0, 25.0])  # [N/m]×3, [N·m/rad]×3
SINGULAR_DAMPING = 1e-6
DT = 1e-3


def _terms(robot, q, v):
    """Independent J (LWA), J̇v (classical), M, pose of the hand."""
    return frame_terms(robot, HAND, q, v)


def _pose_error(target: pin.SE3, pose: pin.SE3) -> np.ndarray:
    return np.r_[target.translation - pose.translation, pin.log3(target.rotation @ pose.rotation.T)]


def _inertia(J, M):
    Linv = J @ np.linalg.solve(M, J.T)
    Lam = np.linalg.inv(Linv + SINGULAR_DAMPING * np.eye(6))
    return Linv, 0.5 * (Lam + Lam.T)


def _offset_target(robot, q, dp=(0.03, -0.02, 0.04), dw=(0.1, -0.05, 0.08)) -> pin.SE3:
    pose = _terms(robot, q, np.zeros(robot.nv))[3]
    return pin.SE3(pin.exp3(np.array(dw)) @ pose.rotation, pose.translation + np.array(dp))


def _state(seed=0):
    rng = np.random.default_rng(seed)
    return PANDA_READY + rng.uniform(-0.2, 0.2, 7), rng.normal(scale=0.3, size=7)


def _impedance_controller(task, robot, *, posture_level=2, posture_target=PANDA_READY, **kwargs):
    """The task on level 1 and a weak posture task (null space) on ``posture_level``."""
    ctrl = WholeBodyController(robot, dt=DT, **kwargs)
    ctrl.add_task(task, level=1)
    hold = PostureTask("posture", robot, kp=10.0, weight=1e-2)
    hold.set_target(posture_target)
    ctrl.add_task(hold, level=posture_level)
    return ctrl


# ---------------------------------------------------------------- the law in the QP
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_realised_acceleration_is_inverse_inertia_times_wrench_plus_drift(seed):
    robot = panda()
    q, v = _state(seed)
    task = CartesianImpedanceTask("imp", HAND, stiffness=STIFFNESS)
    target = _offset_target(robot, q)
    task.set_target(target)
    # the default regularisation 1e-6 would bias the rows by ~1e-4 (relative) here
    ctrl = _impedance_controller(task, robot, regularization=1e-10)
    res = ctrl.solve(q, v)
    assert res.found, res.status
    J, drift, M, pose = _terms(robot, q, v)
    Linv, Lam = _inertia(J, M)
    F = STIFFNESS * _pose_error(target, pose) + critical_damping(Lam, STIFFNESS) @ (-J @ v)
    np.testing.assert_allclose(task.wrench, F, rtol=1e-9, atol=1e-9)
    # level 2 may move level 1's rows by cascade_tolerance = 1e-6 only
    np.testing.assert_allclose(J @ res.qdd + drift, Linv @ F + drift, atol=2e-6)
    # the same task acceleration as the torque law τ = Jᵀ F + h (q̈ = M⁻¹ Jᵀ F)
    np.testing.assert_allclose(J @ res.qdd, J @ np.linalg.solve(M, J.T @ F), atol=2e-6)


def test_stiffness_change_of_0_1_percent_changes_the_torque_continuously():
    """At rest F = K e, so the torque is linear in K: Δτ = 1e-3 (τ − h) exactly. Moving, D ∝
    sqrt(K) too: Δτ is still O(ΔK) (10x smaller for a 10x smaller change) and < 0.2 %.

    The posture task (target = q, so its reference is 0 at rest) sits on the same level: it
    fixes the null-space part of q̈, which otherwise only the regularisation 1e-6 determines
    (to ~1e-3 rad/s² with proxsuite's dual tolerance 1e-9)."""
    robot = panda()
    q, v = _state(3)
    target = _offset_target(robot, q)

    def torque(scale, velocity):
        task = CartesianImpedanceTask("imp", HAND, stiffness=STIFFNESS)
        task.set_target(target)
        ctrl = _impedance_controller(task, robot, posture_level=1, posture_target=q)
        ctrl.solve(q, velocity)  # a tick at the nominal stiffness first
        task.set_stiffness(scale * STIFFNESS)
        res = ctrl.solve(q, velocity)
        assert res.found, res.status
        return res.tau, ctrl.state.h.copy()

    tau0, h = torque(1.0, np.zeros(7))
    tau1, _ = torque(1.001, np.zeros(7))
    np.testing.assert_allclose(tau1 - tau0, 1e-3 * (tau0 - h), rtol=1e-4, atol=1e-9)
    tau0, h = torque(1.0, v)
    d3 = torque(1.001, v)[0] - tau0
    d4 = torque(1.0001, v)[0] - tau0
    assert np.linalg.norm(d3) < 2e-3 * np.linalg.norm(tau0 - h)
    np.testing.assert_allclose(d3, 10.0 * d4, rtol=2e-3, atol=1e-9)


# ---------------------------------------------------------------- closed loop
def _track(robot, ctrl, task, target, q0, duration, plant):
    e0 = _pose_error(target, _terms(robot, q0, np.zeros(7))[3])
    direction = e0 / np.linalg.norm(e0)
    along = []

    def record(k, q, v, res):
        along.append(float(task.error @ direction))

    q, v = simulate(ctrl, q0, np.zeros(7), duration=duration, dt=DT, plant=plant, on_tick=record)
    return e0, np.array(along), _pose_error(target, _terms(robot, q, v)[3]), v


def test_closed_loop_with_forward_dynamics_converges_without_overshoot():
    """Plant: pin.aba with the controller's torque. Step of 5.4 cm and 0.14 rad."""
    robot = panda()
    task = CartesianImpedanceTask("imp", HAND, stiffness=STIFFNESS)
    target = _offset_target(robot, PANDA_READY)
    task.set_target(target)
    ctrl = _impedance_controller(task, robot)
    e0, along, e_final, v = _track(robot, ctrl, task, target, PANDA_READY, 2.0, "aba")
    n0 = np.linalg.norm(e0)
    assert np.linalg.norm(e_final) < n0 / 100
    # critically damped: the error along the step direction does not change sign by more
    # than 1 % of the step
    assert along.min() > -0.01 * n0, along.min() / n0
    assert np.linalg.norm(v) < 1e-2


def test_closed_loop_on_the_mujoco_panda_converges_without_overshoot():
    """Plant: the MuJoCo Panda scene (peg in hand) through MujocoPlant, frame ``peg_tip``,
    3 cm sideways and 2 cm up from 5 cm above the hole."""
    from wbc.models import load
    from wbc.plant import MujocoPlant

    scene = load("panda")
    robot = scene.robot
    plant = MujocoPlant(scene, control_period=DT)
    q0 = np.array(scene.params["q_above_hole_rad"])
    meas = plant.reset(q0)
    task = CartesianImpedanceTask("imp", "peg_tip", stiffness=STIFFNESS)
    ctrl = WholeBodyController(robot, dt=DT)
    ctrl.add_task(task, level=1)
    hold = PostureTask("posture", robot, kp=10.0, weight=1e-2)
    hold.set_target(q0)
    ctrl.add_task(hold, level=2)
    ctrl.state.update(q0, np.zeros(robot.nv))
    start = ctrl.state.placement("peg_tip").copy()
    step = np.array([0.03, 0.0, 0.02])
    target = pin.SE3(start.rotation, start.translation + step)
    task.set_target(target)
    along = []
    for _ in range(1500):
        res = ctrl.solve(meas.q, meas.v, meas.t)
        assert res.found, res.status
        along.append(task.error[:3] @ step / np.linalg.norm(step))
        plant.apply(res.tau)
        meas = plant.step()
    ctrl.state.update(meas.q, meas.v)
    final = ctrl.state.position("peg_tip") - target.translation
    assert np.linalg.norm(final) < np.linalg.norm(step) / 100
    assert min(along) > -0.01 * np.linalg.norm(step)


# ---------------------------------------------------------------- hybrid force-position
def _hybrid(position_axes, rotation=None, **kwargs):
    task = HybridForcePositionTask(
        "hyb", HAND, stiffness=STIFFNESS, position_axes=position_axes, **kwargs
    )
    task.set_task_rotation(np.eye(3) if rotation is None else rotation)
    return task


@pytest.mark.parametrize("angle", [0.0, np.pi / 6])
def test_hybrid_force_axis_with_measured_equal_target_is_target_minus_damping(angle):
    """Task z force-controlled (10 N on the environment), measured = target: the z wrench
    is f* − d_f ẋ_z; the position rows are the 6-D impedance law in task axes."""
    robot = panda()
    q, v = _state(4)
    Rt = pin.exp3(np.array([angle, 0.0, 0.0]))
    Rt6 = np.kron(np.eye(2), Rt)
    target = _offset_target(robot, q)
    d_f = 30.0
    task = _hybrid((1, 1, 0, 1, 1, 1), Rt, force_damping=d_f, force_gain=0.5)
    task.set_target(target)
    f_ref = np.array([0.0, 0.0, 10.0, 0.0, 0.0, 0.0])
    task.set_force_target(f_ref)
    task.set_measured_wrench(Rt6 @ f_ref)
    ctrl = _impedance_controller(task, robot, regularization=1e-10)
    for k in range(3):  # the integral of a zero force error stays zero
        res = ctrl.solve(q, v, k * DT)
        assert res.found, res.status
    J, drift, M, pose = _terms(robot, q, v)
    xdot_task = Rt6.T @ (J @ v)
    F_task = Rt6.T @ task.wrench
    assert abs(F_task[2] - (10.0 - d_f * xdot_task[2])) < 1e-9
    Linv, Lam = _inertia(J, M)
    law = CartesianImpedance(STIFFNESS, dim=6)
    law.set_inertia(Rt6.T @ Lam @ Rt6)
    F_pos = law(0.0, Rt6.T @ _pose_error(target, pose), Rt6.T @ (-J @ v))
    np.testing.assert_allclose(F_task[[0, 1, 3, 4, 5]], F_pos[[0, 1, 3, 4, 5]], atol=1e-9)
    np.testing.assert_allclose(J @ res.qdd, Linv @ task.wrench, atol=2e-6)


def test_hybrid_with_all_position_axes_is_the_impedance_task():
    robot = panda()
    q, v = _state(5)
    target = _offset_target(robot, q)
    wrenches = []
    for task in (
        CartesianImpedanceTask("imp", HAND, stiffness=STIFFNESS),
        _hybrid((1,) * 6),
    ):
        task.set_target(target)
        ctrl = _impedance_controller(task, robot)
        res = ctrl.solve(q, v)
        wrenches.append((task.wrench.copy(), res.tau))
    np.testing.assert_allclose(wrenches[0][0], wrenches[1][0], atol=1e-10)
    np.testing.assert_allclose(wrenches[0][1], wrenches[1][1], atol=1e-6)


def test_hybrid_force_error_gain_and_integral():
    """Measured 4 N below target: F_z = f* + k_f e_f − d_f ẋ_z, then + k_fi e_f t."""
    robot = panda()
    q = PANDA_READY
    v = np.zeros(7)
    task = _hybrid((1, 1, 0, 1, 1, 1), force_gain=0.5, force_integral_gain=2.0)
    task.set_target(_offset_target(robot, q))
    task.set_force_target([0.0, 0.0, 10.0, 0.0, 0.0, 0.0])
    task.set_measured_wrench([0.0, 0.0, 6.0, 0.0, 0.0, 0.0])
    ctrl = _impedance_controller(task, robot)
    ctrl.solve(q, v, 0.0)
    assert abs(task.wrench[2] - (10.0 + 0.5 * 4.0)) < 1e-9
    ctrl.solve(q, v, 0.1)
    assert abs(task.wrench[2] - (10.0 + 0.5 * 4.0 + 2.0 * 4.0 * 0.1)) < 1e-9


def test_hybrid_closed_loop_position_axes_converge_and_force_axis_is_damped():
    """Free space, z force-controlled with f* = f_meas = 0: x, y and the rotation converge
    (> 100x in 2 s) like the impedance; the z velocity, started at 0.1 m/s, is damped out."""
    robot = panda()
    task = _hybrid((1, 1, 0, 1, 1, 1), force_damping=30.0)
    target = _offset_target(robot, PANDA_READY, dp=(0.03, -0.02, 0.0))
    task.set_target(target)
    ctrl = _impedance_controller(task, robot)
    J = _terms(robot, PANDA_READY, np.zeros(7))[0]
    v0 = np.linalg.pinv(J) @ np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
    e0 = _pose_error(target, _terms(robot, PANDA_READY, v0)[3])
    q, v = simulate(ctrl, PANDA_READY, v0, duration=2.0, dt=DT, plant="aba")
    Jf, _, _, pose = _terms(robot, q, v)
    e1 = _pose_error(target, pose)
    axes = [0, 1, 3, 4, 5]
    assert np.linalg.norm(e1[axes]) < np.linalg.norm(e0[axes]) / 100
    assert abs((Jf @ v)[2]) < 1e-3  # [m/s]
    assert abs(e1[2]) < 0.05  # [m]: z drifted while braked, bounded by ẋ0 Λ / d_f


# ---------------------------------------------------------------- input errors
def test_input_errors():
    robot = panda()
    with pytest.raises(InvalidInput, match="task 'hyb': a hybrid task is 6-D"):
        HybridForcePositionTask("hyb", HAND, mask=(1, 1, 1, 0, 0, 0))
    task = _hybrid((1, 1, 0, 1, 1, 1))
    with pytest.raises(InvalidInput, match="task rotation must be a 3x3 rotation matrix"):
        task.set_task_rotation(2.0 * np.eye(3))
    with pytest.raises(InvalidShape, match=r"task 'hyb' position_axes has shape \(3,\)"):
        task.set_position_axes((1, 1, 0))
    with pytest.raises(InvalidInput, match="force target must be 6 finite numbers"):
        task.set_force_target([0.0, 0.0, 1.0])
    with pytest.raises(InvalidInput, match="measured wrench must be 6 finite numbers"):
        task.set_measured_wrench([np.nan] * 6)
    np.testing.assert_allclose(task.task_rotation, np.eye(3))
    imp = CartesianImpedanceTask("imp", HAND, stiffness=STIFFNESS)
    with pytest.raises(InvalidInput, match="stiffness must be finite and >= 0"):
        imp.set_stiffness(-STIFFNESS)
    np.testing.assert_allclose(imp.impedance.stiffness, STIFFNESS)
    with pytest.raises(InvalidInput, match="impedance law has dim 6, the task 3 rows"):
        CartesianImpedanceTask(
            "imp3", HAND, mask=(1, 1, 1, 0, 0, 0), impedance=CartesianImpedance(STIFFNESS)
        )
    ctrl = WholeBodyController(robot, formulation=Formulation.VELOCITY_IK)
    with pytest.raises(StructureError, match="does not support the VELOCITY_IK formulation"):
        ctrl.add_task(imp)
