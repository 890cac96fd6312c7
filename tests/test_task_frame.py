"""FrameTask: error definition, zero error at the target, QP rows, convergence (inverse dynamics
and velocity IK), masked axes left free, local axes, and input errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers_models import PANDA_READY, panda, random_state, simulate, simulate_ik

from wbc import (
    Formulation,
    InvalidFrame,
    InvalidInput,
    InvalidShape,
    RobotState,
    WholeBodyController,
)
from wbc.tasks import FrameTask, PostureTask

HAND = "panda_hand_tcp"
DT = 2e-3


def _pose(robot, q, frame=HAND):
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.frame_id(frame)].copy()


def _goal(seed: int) -> np.ndarray:
    """A reachable goal configuration near the ready posture."""
    return PANDA_READY + np.random.default_rng(seed).uniform(-0.3, 0.3, 7)


def _full_error(robot, q, target: pin.SE3) -> np.ndarray:
    pose = _pose(robot, q)
    return np.r_[target.translation - pose.translation, pin.log3(target.rotation @ pose.rotation.T)]


MASKS = {
    "full": (1, 1, 1, 1, 1, 1),
    "position": (1, 1, 1, 0, 0, 0),
    "orientation": (0, 0, 0, 1, 1, 1),
    "xz_ry": (1, 0, 1, 0, 1, 0),
}


# ---------------------------------------------------------------- error definition
@pytest.mark.parametrize("local", [False, True])
@pytest.mark.parametrize("seed", [0, 1])
def test_zero_error_at_the_target(seed, local):
    robot = panda()
    q, v = random_state(robot, seed)
    state = RobotState(robot)
    state.update(q, v)
    task = FrameTask("ee", HAND, local=local)
    task.set_target(state.placement(HAND), velocity=state.velocity(HAND))
    task.compute(state)
    np.testing.assert_allclose(task.error, 0.0, atol=1e-12)
    np.testing.assert_allclose(task.error_rate, 0.0, atol=1e-12)


def test_error_is_world_offset_and_rotation_vector():
    robot = panda()
    state = RobotState(robot)
    state.update(PANDA_READY, np.zeros(7))
    pose = state.placement(HAND)
    dp, dw = np.array([0.03, -0.02, 0.05]), np.array([0.1, -0.2, 0.15])
    target = pin.SE3(pin.exp3(dw) @ pose.rotation, pose.translation + dp)
    task = FrameTask("ee", HAND)
    task.set_target(target)
    task.compute(state)
    np.testing.assert_allclose(task.error, np.r_[dp, dw], atol=1e-12)
    local = FrameTask("ee_local", HAND, local=True)
    local.set_target(target)
    local.compute(state)
    R = pose.rotation
    np.testing.assert_allclose(local.error, np.r_[R.T @ dp, R.T @ dw], atol=1e-12)


def test_qp_rows_are_pd_reference_minus_drift():
    """build() exposes the rows: A = [J 0], b = ff + kp e + kd ė − J̇v (computed here)."""
    robot = panda()
    q, v = random_state(robot, 4, v_scale=0.5)
    kp = np.array([100.0, 200.0, 300.0, 40.0, 50.0, 60.0])
    task = FrameTask("ee", HAND, kp=kp)
    ctrl = WholeBodyController(robot, dt=DT)
    ctrl.add_task(task)
    target = _pose(robot, _goal(4))
    v_ref = np.array([0.1, 0.0, -0.2, 0.3, 0.0, 0.1])
    a_ref = np.array([1.0, 2.0, 0.0, 0.0, -1.0, 0.5])
    task.set_target(target, velocity=v_ref, acceleration=a_ref)
    problem = ctrl.build(q, v)
    data = robot.model.createData()
    pin.computeAllTerms(robot.model, data, q, v)
    pin.forwardKinematics(robot.model, data, q, v, np.zeros(7))
    fid = robot.frame_id(HAND)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    J = pin.getFrameJacobian(robot.model, data, fid, lwa)
    drift = pin.getFrameClassicalAcceleration(robot.model, data, fid, lwa).vector
    e = _full_error(robot, q, target)
    ed = v_ref - J @ v
    expected_b = a_ref + kp * e + 2 * np.sqrt(kp) * ed - drift
    level = problem.levels[0]
    np.testing.assert_allclose(level.A, J, atol=1e-12)
    np.testing.assert_allclose(level.b, expected_b, atol=1e-9)


def test_solution_realises_the_reference_acceleration():
    """A single feasible 6-D task: J q̈ + J̇v = a* at the solution.

    The default regularisation ε = 1e-6 biases the task by about ε / σ_min(J)² ≈ 2e-5 (relative)
    at this posture; with ε = 1e-10 the task is met to 1e-7."""
    robot = panda()
    task = FrameTask("ee", HAND)
    ctrl = WholeBodyController(robot, dt=DT, regularization=1e-10)
    ctrl.add_task(task)
    q, v = PANDA_READY, np.full(7, 0.2)
    task.set_target(_pose(robot, _goal(2)))
    res = ctrl.solve(q, v)
    state = ctrl.state
    achieved = state.jacobian(HAND) @ res.qdd + state.drift(HAND)
    np.testing.assert_allclose(achieved, task.reference, rtol=1e-7, atol=1e-7)
    assert res.residuals["ee"] < 1e-7


# ---------------------------------------------------------------- convergence
@pytest.mark.parametrize("local", [False, True])
@pytest.mark.parametrize("mask", list(MASKS))
def test_converges_inverse_dynamics(mask, local):
    robot = panda()
    task = FrameTask("ee", HAND, mask=MASKS[mask], local=local)
    ctrl = WholeBodyController(robot, dt=DT)
    ctrl.add_task(task)
    target = _pose(robot, _goal(list(MASKS).index(mask)))
    task.set_target(target)
    rows = np.flatnonzero(MASKS[mask])
    e0 = np.linalg.norm(_full_error(robot, PANDA_READY, target)[rows])
    q, v = simulate(ctrl, PANDA_READY, np.zeros(7), duration=1.0, dt=DT)
    e1 = _full_error(robot, q, target)
    if local:  # the masked rows are in the hand's axes
        R = _pose(robot, q).rotation
        e1 = np.kron(np.eye(2), R.T) @ e1
    assert e0 > 0.05
    assert np.linalg.norm(e1[rows]) < e0 / 100
    assert np.linalg.norm(ctrl.state.jacobian(HAND)[rows] @ v) < 0.01 * e0


@pytest.mark.parametrize("mask", list(MASKS))
def test_converges_velocity_ik(mask):
    robot = panda()
    task = FrameTask("ee", HAND, mask=MASKS[mask], ik_gain=10.0)
    ctrl = WholeBodyController(robot, dt=DT, formulation=Formulation.VELOCITY_IK)
    ctrl.add_task(task)
    target = _pose(robot, _goal(7))
    task.set_target(target)
    rows = np.flatnonzero(MASKS[mask])
    e0 = np.linalg.norm(_full_error(robot, PANDA_READY, target)[rows])
    q = simulate_ik(ctrl, PANDA_READY, duration=1.0, dt=DT)
    assert np.linalg.norm(_full_error(robot, q, target)[rows]) < e0 / 100


def test_velocity_ik_rows_are_gain_times_error():
    robot = panda()
    task = FrameTask("ee", HAND, ik_gain=7.0)
    ctrl = WholeBodyController(robot, dt=DT, formulation=Formulation.VELOCITY_IK)
    ctrl.add_task(task)
    target = _pose(robot, _goal(3))
    v_ref = np.array([0.1, 0.2, 0.0, 0.0, 0.0, -0.3])
    task.set_target(target, velocity=v_ref)
    problem = ctrl.build(PANDA_READY, np.zeros(7))
    expected = v_ref + 7.0 * _full_error(robot, PANDA_READY, target)
    np.testing.assert_allclose(problem.levels[0].b, expected, atol=1e-12)
    res = ctrl.solve(PANDA_READY, np.zeros(7))
    np.testing.assert_allclose(ctrl.state.jacobian(HAND) @ res.v, expected, atol=1e-5)


# ---------------------------------------------------------------- masks and axes
def test_position_task_leaves_orientation_free():
    """The orientation target does not change the solution of a position-only task, and after
    convergence the orientation is not the (ignored) orientation target."""
    robot = panda()
    pose = _pose(robot, _goal(5))
    results = []
    for rot in (np.eye(3), pin.exp3(np.array([0.0, 1.0, 0.5]))):
        task = FrameTask.position("ee", HAND)
        ctrl = WholeBodyController(robot, dt=DT)
        ctrl.add_task(task)
        task.set_target(pin.SE3(rot, pose.translation))
        results.append(ctrl.solve(PANDA_READY, np.zeros(7)).qdd)
    np.testing.assert_allclose(results[0], results[1], atol=1e-12)
    full = FrameTask("ee", HAND)
    ctrl = WholeBodyController(robot, dt=DT)
    ctrl.add_task(full)
    full.set_target(pin.SE3(np.eye(3), pose.translation))
    assert np.linalg.norm(ctrl.solve(PANDA_READY, np.zeros(7)).qdd - results[0]) > 1.0

    task = FrameTask.position("ee", HAND)
    ctrl = WholeBodyController(robot, formulation=Formulation.VELOCITY_IK, dt=DT)
    ctrl.add_task(task)
    target = pin.SE3(pin.exp3(np.array([0.0, 1.0, 0.5])), pose.translation)
    task.set_target(target)
    q = simulate_ik(ctrl, PANDA_READY, duration=1.0, dt=DT)
    err = _full_error(robot, q, target)
    assert np.linalg.norm(err[:3]) < 1e-4
    assert np.linalg.norm(err[3:]) > 0.3


def test_masked_axis_is_left_free():
    """A (x, y) task: the z target has no effect on the solution."""
    robot = panda()
    pose = _pose(robot, _goal(6))
    sols = []
    for dz in (0.0, 0.2):
        task = FrameTask("ee", HAND, mask=(1, 1, 0, 0, 0, 0))
        ctrl = WholeBodyController(robot, dt=DT)
        ctrl.add_task(task)
        task.set_position_target(pose.translation + [0.0, 0.0, dz])
        sols.append(ctrl.solve(PANDA_READY, np.zeros(7)).qdd)
        assert task.dim == 2
    np.testing.assert_allclose(sols[0], sols[1], atol=1e-12)


def test_full_local_task_has_the_same_solution_as_the_world_task():
    """Rotating all 6 rows by an orthogonal matrix does not change a uniform-weight LSQ."""
    robot = panda()
    q, v = random_state(robot, 9, v_scale=0.3)
    target = _pose(robot, _goal(9))
    sols = []
    for local in (False, True):
        task = FrameTask("ee", HAND, local=local, kp=50.0)
        ctrl = WholeBodyController(robot, dt=DT, joint_limits=False, torque_limits=False)
        ctrl.add_task(task)
        task.set_target(target)
        sols.append(ctrl.solve(q, v).qdd)
    np.testing.assert_allclose(sols[0], sols[1], rtol=1e-6, atol=1e-6)


def test_set_position_target_keeps_the_orientation_target():
    task = FrameTask("ee", HAND)
    rot = pin.exp3(np.array([0.3, 0.0, 0.0]))
    task.set_target(pin.SE3(rot, np.zeros(3)))
    task.set_position_target([0.1, 0.2, 0.3], velocity=[0.0, 0.0, 1.0])
    np.testing.assert_allclose(task.target.rotation, rot)
    np.testing.assert_allclose(task.target.translation, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(task.target_velocity, [0, 0, 1, 0, 0, 0])


def test_lower_level_posture_does_not_disturb_the_frame_task():
    robot = panda()
    task = FrameTask("ee", HAND)
    posture = PostureTask(
        "posture", robot, target=dict(zip(robot.joint_names, _goal(1), strict=True))
    )
    ctrl = WholeBodyController(robot, dt=DT, regularization=1e-10)
    ctrl.add_task(task, level=1)
    ctrl.add_task(posture, level=2)
    task.set_target(_pose(robot, _goal(8)))
    res = ctrl.solve(PANDA_READY, np.zeros(7))
    state = ctrl.state
    achieved = state.jacobian(HAND) @ res.qdd + state.drift(HAND)
    # level 2 keeps level 1's task values within cascade_tolerance = 1e-6
    np.testing.assert_allclose(achieved, task.reference, atol=2e-6)
    assert res.residuals["posture"] > 1e-3  # the posture is only served in the null space


# ---------------------------------------------------------------- input errors
def test_set_target_errors():
    task = FrameTask("ee", HAND)
    with pytest.raises(InvalidInput, match="task 'ee': target must be a pinocchio.SE3"):
        task.set_target(np.eye(4))
    with pytest.raises(InvalidInput, match="target velocity must be 6 finite numbers"):
        task.set_target(pin.SE3.Identity(), velocity=[0.0, 1.0])
    with pytest.raises(InvalidInput, match="target acceleration must be 6 finite numbers"):
        task.set_target(pin.SE3.Identity(), acceleration=[np.nan] * 6)
    with pytest.raises(InvalidInput, match="position must be 3 finite numbers"):
        task.set_position_target([0.0, np.inf, 0.0])
    # nothing half-applied
    assert task.target == pin.SE3.Identity()


def test_constructor_errors():
    with pytest.raises(InvalidShape, match=r"task 'ee' mask has shape \(5,\), expected \(6,\)"):
        FrameTask("ee", HAND, mask=(1, 1, 1, 0, 0))
    with pytest.raises(InvalidInput, match="the mask selects no axis"):
        FrameTask("ee", HAND, mask=(0,) * 6)
    with pytest.raises(InvalidInput, match="kp must be finite and >= 0"):
        FrameTask("ee", HAND, kp=-1.0)
    with pytest.raises(InvalidShape, match="task 'ee' weight has shape"):
        FrameTask.position("ee", HAND, weight=np.ones(6))
    with pytest.raises(InvalidInput, match="task name must be a non-empty string"):
        FrameTask("", HAND)


def test_unknown_frame_is_reported_with_the_valid_frames():
    robot = panda()
    ctrl = WholeBodyController(robot, dt=DT)
    with pytest.raises(
        InvalidFrame, match="unknown frame 'panda_hnad'; valid frames: .*panda_hand"
    ):
        ctrl.add_task(FrameTask("ee", "panda_hnad"))
    assert "ee" not in ctrl.tasks  # nothing half-applied
    assert ctrl.solve(PANDA_READY, np.zeros(7)).status == "no task: nothing to solve"


def test_add_task_rejects_an_unknown_frame():
    ctrl = WholeBodyController(panda(), dt=DT)
    with pytest.raises(InvalidFrame, match="panda_hnad"):
        ctrl.add_task(FrameTask("ee", "panda_hnad"))
