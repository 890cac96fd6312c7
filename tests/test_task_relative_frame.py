"""RelativeFrameTask: the pose of frame A in frame B (B's axes), on the fixed and the
free-floating Panda: error definition, invariance to the base, convergence, masks, errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers_models import (
    PANDA_READY,
    panda,
    panda_floating,
    random_state,
    simulate,
    simulate_ik,
)

from wbc import Formulation, InvalidInput, RobotState, WholeBodyController
from wbc.tasks import RelativeFrameTask

A, B = "panda_hand_tcp", "panda_link3"
DT = 2e-3


def _relative(robot, q) -> pin.SE3:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.frame_id(B)].actInv(data.oMf[robot.frame_id(A)])


def _error(robot, q, target: pin.SE3) -> np.ndarray:
    rel = _relative(robot, q)
    return np.r_[target.translation - rel.translation, pin.log3(target.rotation @ rel.rotation.T)]


def _floating(q_joints: np.ndarray, seed: int = 0) -> np.ndarray:
    """Floating-base configuration: a random base pose and the given joints."""
    q, _ = random_state(panda_floating(), seed)
    q[7:] = q_joints
    return q


def _goal(seed: int) -> np.ndarray:
    return PANDA_READY + np.random.default_rng(seed).uniform(-0.3, 0.3, 7)


def test_zero_error_at_the_target_and_error_in_b_axes():
    robot = panda()
    q, v = random_state(robot, 0)
    state = RobotState(robot)
    state.update(q, v)
    task = RelativeFrameTask("rel", A, B)
    rel = _relative(robot, q)
    task.set_target(rel)
    task.compute(state)
    np.testing.assert_allclose(task.error, 0.0, atol=1e-12)
    # offset the target by d (B's axes) and by a rotation w: the error is (d, w)
    d, w = np.array([0.02, -0.01, 0.03]), np.array([0.05, 0.1, -0.2])
    task.set_target(pin.SE3(pin.exp3(w) @ rel.rotation, rel.translation + d))
    task.compute(state)
    np.testing.assert_allclose(task.error, np.r_[d, w], atol=1e-12)
    # ė = −J v (the target does not move)
    np.testing.assert_allclose(task.error_rate, -task.J @ v, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_floating_base_motion_does_not_change_the_relative_pose(seed):
    """Both frames move with the base: the Jacobian's six base columns are zero, and the error
    is the same for any base pose."""
    robot = panda_floating()
    q, v = random_state(robot, seed)
    state = RobotState(robot)
    state.update(q, v)
    task = RelativeFrameTask("rel", A, B)
    task.set_target(_relative(robot, _floating(_goal(seed))))
    task.compute(state)
    np.testing.assert_allclose(task.J[:, :6], 0.0, atol=1e-12)
    error = task.error.copy()
    q2 = _floating(q[7:], seed + 10)
    state.update(q2, v)
    task.compute(state)
    np.testing.assert_allclose(task.error, error, atol=1e-12)
    # the same as the fixed-base robot's rows for the joints
    fixed = RobotState(panda())
    fixed.update(q[7:], v[6:])
    task_fixed = RelativeFrameTask("rel", A, B)
    task_fixed.set_target(task.target)
    task_fixed.compute(fixed)
    np.testing.assert_allclose(task_fixed.J, task.J[:, 6:], atol=1e-12)
    np.testing.assert_allclose(task_fixed.drift, task.drift, atol=1e-10)


@pytest.mark.parametrize("floating", [False, True])
def test_converges_inverse_dynamics(floating):
    """Fixed base; and the free-floating Panda in free fall (internal motion only)."""
    robot = panda_floating() if floating else panda()
    q0 = _floating(PANDA_READY) if floating else PANDA_READY.copy()
    task = RelativeFrameTask("rel", A, B)
    ctrl = WholeBodyController(robot, dt=DT)
    ctrl.add_task(task)
    target = _relative(robot, _floating(_goal(3)) if floating else _goal(3))
    task.set_target(target)
    e0 = np.linalg.norm(_error(robot, q0, target))
    q, v = simulate(ctrl, q0, np.zeros(robot.nv), duration=1.0, dt=DT)
    assert e0 > 0.05
    assert np.linalg.norm(_error(robot, q, target)) < e0 / 100
    if floating:  # it fell freely: base velocity ≈ g t in world z
        base_world_velocity = pin.XYZQUATToSE3(q[:7]).rotation @ v[:3]
        assert abs(base_world_velocity[2] + 9.81) < 0.5


def test_converges_velocity_ik():
    robot = panda()
    task = RelativeFrameTask("rel", A, B)
    ctrl = WholeBodyController(robot, dt=DT, formulation=Formulation.VELOCITY_IK)
    ctrl.add_task(task)
    target = _relative(robot, _goal(4))
    task.set_target(target)
    e0 = np.linalg.norm(_error(robot, PANDA_READY, target))
    q = simulate_ik(ctrl, PANDA_READY, duration=1.0, dt=DT)
    assert np.linalg.norm(_error(robot, q, target)) < e0 / 100


def test_masked_rows_leave_the_other_axes_free():
    """Translation-only: the target rotation has no effect on the solution."""
    robot = panda()
    rel = _relative(robot, _goal(5))
    sols = []
    for w in (np.zeros(3), np.array([0.5, -0.5, 0.2])):
        task = RelativeFrameTask("rel", A, B, mask=(1, 1, 1, 0, 0, 0))
        ctrl = WholeBodyController(robot, dt=DT)
        ctrl.add_task(task)
        task.set_target(pin.SE3(pin.exp3(w), rel.translation))
        sols.append(ctrl.solve(PANDA_READY, np.zeros(7)).qdd)
        assert task.dim == 3
    np.testing.assert_allclose(sols[0], sols[1], atol=1e-12)


def test_input_errors():
    with pytest.raises(InvalidInput, match="task 'rel': mask must be 6 booleans"):
        RelativeFrameTask("rel", A, B, mask=(0,) * 6)
    with pytest.raises(InvalidInput, match="task 'rel': mask must be 6 booleans"):
        RelativeFrameTask("rel", A, B, mask=(1, 1, 1))
    task = RelativeFrameTask("rel", A, B)
    with pytest.raises(InvalidInput, match="task 'rel': target must be a pinocchio.SE3"):
        task.set_target(np.eye(4))
    assert task.target == pin.SE3.Identity()
