"""MomentumTask: J = A_g, proportional reference rows, convergence, and centroidal physics at
the solution (free flight cannot change momentum; on two feet the rate of momentum equals the
contact wrench about the CoM plus gravity)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers_models import PANDA_READY, g1, panda, panda_floating, random_state, simulate

from wbc import (
    Formulation,
    InvalidInput,
    RobotState,
    StructureError,
    SurfaceContact,
    WholeBodyController,
)
from wbc.tasks import ComTask, FrameTask, MomentumTask, PostureTask

DT = 2e-3
GRAVITY = np.array([0.0, 0.0, -9.81])


def _momentum(robot, q, v):
    return pin.computeCentroidalMomentum(robot.model, robot.model.createData(), q, v).vector


@pytest.mark.parametrize("floating", [False, True])
def test_jacobian_is_centroidal_map_and_zero_error_at_target(floating):
    robot = panda_floating() if floating else panda()
    q, v = random_state(robot, 1)
    state = RobotState(robot)
    state.update(q, v)
    task = MomentumTask()
    Ag = pin.computeCentroidalMap(robot.model, robot.model.createData(), q)
    task.compute(state)
    np.testing.assert_allclose(task.J, Ag, atol=1e-12)
    h = _momentum(robot, q, v)
    task.set_target(h)
    task.compute(state)
    np.testing.assert_allclose(task.error, 0.0, atol=1e-10)
    ang = MomentumTask.angular()
    ang.set_target(np.r_[0, 0, 0, 1.0, 2.0, 3.0])
    ang.compute(state)
    np.testing.assert_allclose(ang.error, [1.0, 2.0, 3.0] - h[3:], atol=1e-10)
    assert MomentumTask.linear().dim == 3


def test_rows_are_proportional_reference_minus_drift():
    """b = ḣ_ff + kp (h* − A_g v) − Ȧ_g v (the default controller has no derivative term)."""
    robot = panda()
    q, v = random_state(robot, 2)
    task = MomentumTask(kp=7.0)
    ctrl = WholeBodyController(robot, dt=DT)
    ctrl.add_task(task)
    h_ref, rate_ref = np.arange(6.0), np.linspace(-1, 1, 6)
    task.set_target(h_ref, rate_ref)
    problem = ctrl.build(q, v)
    data = robot.model.createData()
    pin.computeCentroidalMapTimeVariation(robot.model, data, q, v)
    expected = rate_ref + 7.0 * (h_ref - data.Ag @ v) - data.dAg @ v
    np.testing.assert_allclose(problem.levels[0].b, expected, atol=1e-10)


def test_momentum_of_a_fixed_base_arm_converges_to_zero():
    robot = panda()
    v0 = np.random.default_rng(3).normal(scale=0.5, size=7)
    task = MomentumTask(kp=10.0)
    ctrl = WholeBodyController(robot, dt=DT)
    ctrl.add_task(task, level=1)
    ctrl.add_task(
        PostureTask(
            "posture", robot, target=dict(zip(robot.joint_names, PANDA_READY, strict=True))
        ),
        level=2,
    )
    h0 = np.linalg.norm(_momentum(robot, PANDA_READY, v0))
    q, v = simulate(ctrl, PANDA_READY, v0, duration=1.0, dt=DT)
    assert h0 > 0.1
    assert np.linalg.norm(_momentum(robot, q, v)) < h0 / 100


@pytest.mark.parametrize("solver", ["proxsuite", "daqp"])
@pytest.mark.parametrize("rate", [(0.0,) * 6, (5.0, 0.0, 30.0, 1.0, -2.0, 3.0)])
def test_free_flight_cannot_change_momentum(solver, rate):
    """Floating Panda, no contact: whatever the task asks, ḣ = A_g q̈ + Ȧ_g v = [m g; 0].

    The task rows span the same space as the floating-base equality rows and conflict with
    them (with proxsuite's eps_abs = 1e-9 this needed ~1900 iterations and fell back)."""
    robot = panda_floating()
    q, v = random_state(robot, 4, v_scale=0.5)
    task = MomentumTask(kp=10.0)
    ctrl = WholeBodyController(robot, dt=DT, solver=solver)
    ctrl.add_task(task)
    task.set_target(np.zeros(6), rate=np.array(rate))
    res = ctrl.solve(q, v)
    assert res.found, res.status
    state = ctrl.state
    rate = state.centroidal_matrix @ res.qdd + state.centroidal_drift
    np.testing.assert_allclose(rate, np.r_[state.mass * GRAVITY, 0, 0, 0], atol=1e-6)
    assert res.residuals["momentum"] > 1.0  # the task could not be met


def test_humanoid_angular_momentum_is_damped_on_two_feet():
    """G1 on two rigid feet, arms swinging: the angular momentum decays > 100x in 1 s, and at
    every tick ḣ_g = [Σ f + m g; Σ (p_i − c) × f_i] (Newton–Euler about the CoM)."""
    scene = g1()
    robot, q0 = scene.robot, scene.params["q_stand"]
    ctrl = WholeBodyController(robot, dt=DT)
    corners = {}
    for side in ("left", "right"):
        c = SurfaceContact(
            f"{side}_foot",
            f"{side}_sole",
            half_length=scene.params["foot_half_length_m"],
            half_width=scene.params["foot_half_width_m"],
            mu=0.7,
        )
        ctrl.add_contact(c)
        corners[c.name] = c
    ang = MomentumTask.angular(kp=10.0)
    com = ComTask()
    state = RobotState(robot)
    state.update(q0, np.zeros(robot.nv))
    com.set_target(state.com)
    pelvis = FrameTask.orientation("pelvis", "pelvis")
    pelvis.set_target(state.placement("pelvis"))
    posture = PostureTask("posture", robot, weight=1e-2)
    posture.set_target(q0[robot.actuated_q])
    ctrl.add_task(ang, level=1)
    ctrl.add_task(com, level=1)
    ctrl.add_task(pelvis, level=2)
    ctrl.add_task(posture, level=2)
    v0 = np.zeros(robot.nv)
    arms = [robot.v_index(j) for j in robot.joint_names if "shoulder" in j or "elbow" in j]
    v0[arms] = np.random.default_rng(0).normal(scale=1.0, size=len(arms))
    worst = [0.0]

    def check(k, q, v, res):
        st = ctrl.state
        rate = st.centroidal_matrix @ res.qdd + st.centroidal_drift
        wrench = np.zeros(6)
        wrench[:3] = st.mass * GRAVITY
        for name, contact in corners.items():
            f = res.forces[name].reshape(4, 3)
            pts = st.position(contact.frame) + contact.corners_local @ st.rotation(contact.frame).T
            wrench[:3] += f.sum(0)
            wrench[3:] += np.cross(pts - st.com, f).sum(0)
        worst[0] = max(worst[0], np.max(np.abs(rate - wrench)))

    h0 = np.linalg.norm(_momentum(robot, q0, v0)[3:])
    q, v = simulate(ctrl, q0, v0, duration=1.0, dt=DT, on_tick=check)
    assert h0 > 0.1
    assert np.linalg.norm(_momentum(robot, q, v)[3:]) < h0 / 100
    assert worst[0] < 1e-6 * scene.params["robot_mass_kg"] * 9.81


def test_input_errors():
    with pytest.raises(InvalidInput, match="task 'momentum': mask must be 6 booleans"):
        MomentumTask(mask=(1, 1, 1))
    task = MomentumTask()
    with pytest.raises(InvalidInput, match="momentum and rate must be 6 finite numbers"):
        task.set_target(np.zeros(3))
    with pytest.raises(InvalidInput, match="momentum and rate must be 6 finite numbers"):
        task.set_target(np.zeros(6), rate=np.full(6, np.nan))
    np.testing.assert_allclose(task.target, 0.0)
    ctrl = WholeBodyController(panda(), formulation=Formulation.VELOCITY_IK)
    with pytest.raises(StructureError, match="does not support the VELOCITY_IK formulation"):
        ctrl.add_task(MomentumTask())
    assert ctrl.tasks == {}
