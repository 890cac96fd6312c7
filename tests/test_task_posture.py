"""PostureTask and JointTask: targets by name, row selection, convergence (ID and IK, fixed and
floating base, the double pendulum), trajectory tracking with feedforward, and input errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers_models import (
    PANDA_READY,
    panda,
    panda_floating,
    pendulum,
    random_state,
    simulate,
    simulate_ik,
)

from wbc import Formulation, InvalidInput, InvalidJoint, RobotState, WholeBodyController
from wbc.tasks import JointTask, PostureTask

DT = 2e-3


def test_targets_by_name_and_neutral_default():
    robot = panda()
    task = PostureTask("posture", robot, target={"panda_joint4": -1.5, "panda_joint2": 0.3})
    expected = robot.neutral()
    expected[robot.q_index("panda_joint4")] = -1.5
    expected[robot.q_index("panda_joint2")] = 0.3
    np.testing.assert_allclose(task.target, expected)
    # joint4's neutral value is clipped into its limits [-3.07, -0.07]
    assert robot.position_lower[3] <= PostureTask("p", robot).target[3] <= robot.position_upper[3]
    task.set_target({"panda_joint1": 0.5})  # the others keep their targets
    assert task.target[0] == 0.5 and task.target[3] == -1.5


@pytest.mark.parametrize("floating", [False, True])
def test_zero_error_at_the_target_and_selection_jacobian(floating):
    robot = panda_floating() if floating else panda()
    q, v = random_state(robot, 2)
    joints = ["panda_joint6", "panda_joint1"]
    task = JointTask("j", robot, joints=joints)
    state = RobotState(robot)
    state.update(q, v)
    iq = [robot.q_index(j) for j in joints]
    iv = [robot.v_index(j) for j in joints]
    task.set_trajectory_point(q[iq], v[iv])
    task.compute(state)
    np.testing.assert_allclose(task.error, 0.0, atol=1e-15)
    np.testing.assert_allclose(task.error_rate, 0.0, atol=1e-15)
    np.testing.assert_allclose(task.J @ v, v[iv], atol=1e-15)
    assert task.J.shape == (2, robot.nv) and task.J.sum() == 2.0
    np.testing.assert_allclose(task.drift, 0.0)


@pytest.mark.parametrize(
    ("robot_name", "formulation"),
    [
        ("panda", Formulation.INVERSE_DYNAMICS),
        ("panda", Formulation.VELOCITY_IK),
        ("panda_floating", Formulation.INVERSE_DYNAMICS),
        ("panda_floating", Formulation.VELOCITY_IK),
        ("pendulum", Formulation.INVERSE_DYNAMICS),
        ("pendulum", Formulation.VELOCITY_IK),
    ],
)
def test_posture_converges(robot_name, formulation):
    """From a seeded start to a seeded target; the floating Panda falls freely meanwhile."""
    robot = {"panda": panda, "panda_floating": panda_floating, "pendulum": pendulum}[robot_name]()
    rng = np.random.default_rng(5)
    q0 = robot.neutral()
    if robot_name == "pendulum":
        q0[:] = [0.5, -1.0]
        goal = np.array([-0.7, 1.2])
    else:
        q0[robot.actuated_q] = PANDA_READY
        goal = PANDA_READY + rng.uniform(-0.4, 0.4, 7)
    task = PostureTask("posture", robot, target=dict(zip(robot.joint_names, goal, strict=True)))
    ctrl = WholeBodyController(robot, dt=DT, formulation=formulation)
    ctrl.add_task(task)
    if formulation is Formulation.INVERSE_DYNAMICS:
        q, _ = simulate(ctrl, q0, np.zeros(robot.nv), duration=1.0, dt=DT)
    else:
        q = simulate_ik(ctrl, q0, duration=1.0, dt=DT)
    e0 = np.linalg.norm(goal - q0[robot.actuated_q])
    assert np.linalg.norm(goal - q[robot.actuated_q]) < e0 / 100


def test_joint_task_tracks_a_trajectory_with_feedforward():
    """q*(t) = q0 + A sin(ω t) on three joints, started on the trajectory and integrated exactly
    for a constant q̈ over each tick: with v*, a* feedforward the error stays below 2e-4 rad
    (what remains is the zero-order hold of a*, which lags by dt/2: jerk · dt / (2 kp) ≈ 6e-5
    rad); with the position target only, it is more than 100x larger."""
    robot = panda()
    joints = ["panda_joint1", "panda_joint4", "panda_joint6"]
    iq = [robot.q_index(j) for j in joints]
    amp, omega = np.array([0.3, 0.2, 0.4]), np.array([3.0, 4.0, 5.0])

    def point(t):
        s, c = np.sin(omega * t), np.cos(omega * t)
        return PANDA_READY[iq] + amp * s, amp * omega * c, -amp * omega**2 * s

    worst = {}
    for feedforward in (True, False):
        task = JointTask("traj", robot, joints=joints, kp=400.0)
        ctrl = WholeBodyController(robot, dt=1e-3)
        ctrl.add_task(task)
        q, v = PANDA_READY.copy(), np.zeros(7)
        v[iq] = point(0.0)[1]
        err = 0.0
        for k in range(1000):
            t = k * 1e-3
            p, pv, pa = point(t)
            if feedforward:
                task.set_trajectory_point(p, pv, pa)
            else:
                task.set_trajectory_point(p)
            res = ctrl.solve(q, v, t)
            err = max(err, np.max(np.abs(q[iq] - p)))
            q = pin.integrate(robot.model, q, v * 1e-3 + 0.5e-6 * res.qdd)
            v = v + res.qdd * 1e-3
        worst[feedforward] = err
    assert worst[True] < 2e-4
    assert worst[False] > 100 * worst[True]


def test_joint_task_rows_in_velocity_ik():
    robot = panda()
    task = JointTask("j", robot, joints=["panda_joint3"], ik_gain=5.0)
    ctrl = WholeBodyController(robot, dt=DT, formulation=Formulation.VELOCITY_IK)
    ctrl.add_task(task)
    task.set_trajectory_point([0.2], [0.1])
    problem = ctrl.build(PANDA_READY, np.zeros(7))
    np.testing.assert_allclose(problem.levels[0].b, [0.1 + 5.0 * (0.2 - PANDA_READY[2])])
    res = ctrl.solve(PANDA_READY, np.zeros(7))
    assert abs(res.v[2] - problem.levels[0].b[0]) < 1e-5  # regularisation 1e-6 (relative)
    np.testing.assert_allclose(
        np.delete(res.v, 2), 0.0, atol=1e-9
    )  # the others: not moved  # the others are free


def test_input_errors():
    robot = panda()
    with pytest.raises(InvalidJoint, match="unknown joint 'panda_joint9'; valid joints: .*"):
        JointTask("j", robot, joints=["panda_joint1", "panda_joint9"])
    with pytest.raises(InvalidInput, match="joints listed twice"):
        JointTask("j", robot, joints=["panda_joint1", "panda_joint1"])
    task = PostureTask("posture", robot, joints=["panda_joint1", "panda_joint2"])
    before = task.target.copy()
    with pytest.raises(InvalidJoint, match="unknown joint 'panda_joint3'; valid joints: "):
        task.set_target({"panda_joint1": 0.1, "panda_joint3": 0.2})
    with pytest.raises(InvalidInput, match="target needs 2 values, got shape"):
        task.set_target(np.zeros(7))
    np.testing.assert_allclose(task.target, before)  # nothing half-applied
    with pytest.raises(InvalidInput, match=r"velocity must be 2 finite numbers \(joints"):
        task.set_trajectory_point([0.0, 0.0], [np.nan, 0.0])
    with pytest.raises(InvalidInput, match="position must be 2 finite numbers"):
        task.set_trajectory_point([0.0])
