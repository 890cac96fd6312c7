"""ComTask: error definition, convergence (fixed-base Panda in inverse dynamics and velocity IK,
the G1 humanoid on two rigid foot contacts), masked axes, Newton's law at the solution, errors."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers_models import PANDA_READY, g1, panda, random_state, simulate, simulate_ik

from wbc import (
    Formulation,
    InvalidInput,
    InvalidShape,
    RobotState,
    SurfaceContact,
    WholeBodyController,
)
from wbc.tasks import ComTask, FrameTask, PostureTask

DT = 2e-3
GRAVITY = np.array([0.0, 0.0, -9.81])


def _com(robot, q):
    return pin.centerOfMass(robot.model, robot.model.createData(), q)


def test_zero_error_at_the_target_and_error_definition():
    robot = panda()
    q, v = random_state(robot, 0)
    state = RobotState(robot)
    state.update(q, v)
    c, vc = _com(robot, q), state.com_jacobian @ v
    task = ComTask()
    task.set_target(c, velocity=vc)
    task.compute(state)
    np.testing.assert_allclose(task.error, 0.0, atol=1e-12)
    np.testing.assert_allclose(task.error_rate, 0.0, atol=1e-12)
    xy = ComTask("com_xy", mask=(1, 1, 0))
    offset = np.array([0.01, -0.02, 0.5])
    xy.set_target(c + offset, acceleration=[1.0, 2.0, 3.0])
    xy.compute(state)
    np.testing.assert_allclose(xy.error, offset[:2], atol=1e-12)
    np.testing.assert_allclose(xy.acceleration_ff, [1.0, 2.0])
    assert xy.J.shape == (2, robot.nv)


def test_converges_inverse_dynamics_and_velocity_ik():
    robot = panda()
    c0 = _com(robot, PANDA_READY)
    target = c0 + np.array([0.03, -0.02, 0.02])
    for formulation in (Formulation.INVERSE_DYNAMICS, Formulation.VELOCITY_IK):
        task = ComTask()
        ctrl = WholeBodyController(robot, dt=DT, formulation=formulation)
        ctrl.add_task(task)
        task.set_target(target)
        if formulation is Formulation.INVERSE_DYNAMICS:
            q, _ = simulate(ctrl, PANDA_READY, np.zeros(7), duration=1.0, dt=DT)
        else:
            q = simulate_ik(ctrl, PANDA_READY, duration=1.0, dt=DT)
        e0 = np.linalg.norm(target - c0)
        assert np.linalg.norm(target - _com(robot, q)) < e0 / 100, formulation


def test_masked_axis_is_left_free():
    robot = panda()
    c0 = _com(robot, PANDA_READY)
    sols = []
    for dz in (0.0, 0.3):
        task = ComTask(mask=(1, 1, 0))
        ctrl = WholeBodyController(robot, dt=DT)
        ctrl.add_task(task)
        task.set_target(c0 + [0.02, 0.01, dz])
        sols.append(ctrl.solve(PANDA_READY, np.zeros(7)).qdd)
    np.testing.assert_allclose(sols[0], sols[1], atol=1e-12)
    assert np.linalg.norm(sols[0]) > 0.1


@pytest.fixture(scope="module")
def humanoid():
    scene = g1()
    return scene.robot, scene.params["q_stand"].copy(), scene.params


def _feet(params, **kwargs):
    return [
        SurfaceContact(
            f"{side}_foot",
            f"{side}_sole",
            half_length=params["foot_half_length_m"],
            half_width=params["foot_half_width_m"],
            mu=0.7,
            **kwargs,
        )
        for side in ("left", "right")
    ]


def test_humanoid_com_converges_on_two_feet_and_obeys_newton(humanoid):
    """G1 on two rigid 4-corner feet: CoM 4 cm toward the left foot and 3 cm down.

    At every tick the contact forces satisfy ``Σ λ = m (c̈ − g)`` with ``c̈ = J_c q̈ + J̇_c v``,
    the corner normal forces are >= 0, and the feet do not move."""
    robot, q0, params = humanoid
    ctrl = WholeBodyController(robot, dt=DT)
    for contact in _feet(params):
        ctrl.add_contact(contact)
    com = ComTask(kp=100.0)
    ctrl.add_task(com, level=1)
    posture = PostureTask("posture", robot, weight=1e-2)
    posture.set_target(q0[robot.actuated_q])
    pelvis = FrameTask.orientation("pelvis", "pelvis", weight=1.0)
    ctrl.add_task(posture, level=2)
    ctrl.add_task(pelvis, level=2)
    state = RobotState(robot)
    state.update(q0, np.zeros(robot.nv))
    pelvis.set_target(state.placement("pelvis"))
    c0 = state.com.copy()
    target = c0 + np.array([0.0, 0.04, -0.03])
    com.set_target(target)
    mass = state.mass
    worst = {"newton": 0.0, "normal": np.inf}

    def check(k, q, v, res):
        st = ctrl.state
        total = res.forces["left_foot"].reshape(4, 3).sum(0)
        total += res.forces["right_foot"].reshape(4, 3).sum(0)
        acc = st.com_jacobian @ res.qdd + st.com_drift
        worst["newton"] = max(worst["newton"], np.max(np.abs(total - mass * (acc - GRAVITY))))
        for name in ("left_foot", "right_foot"):
            worst["normal"] = min(worst["normal"], res.forces[name].reshape(4, 3)[:, 2].min())

    q, v = simulate(ctrl, q0, np.zeros(robot.nv), duration=1.5, dt=DT, on_tick=check)
    e0 = np.linalg.norm(target - c0)
    assert np.linalg.norm(target - _com(robot, q)) < e0 / 100
    assert worst["newton"] < 1e-6 * mass * 9.81
    assert worst["normal"] > -1e-6
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    d0 = robot.model.createData()
    pin.framesForwardKinematics(robot.model, d0, q0)
    for side in ("left", "right"):
        fid = robot.frame_id(f"{side}_sole")
        drift = np.linalg.norm(data.oMf[fid].translation - d0.oMf[fid].translation)
        assert drift < 1e-4  # [m] over 1.5 s of integration


def test_input_errors():
    with pytest.raises(InvalidShape, match=r"task 'com' mask has shape \(2,\)"):
        ComTask(mask=(1, 1))
    with pytest.raises(InvalidShape, match="with at least one axis"):
        ComTask(mask=(0, 0, 0))
    task = ComTask()
    with pytest.raises(InvalidInput, match="task 'com': CoM position must be 3 finite numbers"):
        task.set_target([0.0, 1.0])
    with pytest.raises(InvalidInput, match="CoM velocity must be 3 finite numbers"):
        task.set_target([0.0, 0.0, 1.0], velocity=[np.nan, 0.0, 0.0])
    with pytest.raises(InvalidInput, match="CoM acceleration must be 3 finite numbers"):
        task.set_target([0.0, 0.0, 1.0], acceleration=[0.0] * 4)
    np.testing.assert_allclose(task.target, 0.0)  # nothing half-applied
