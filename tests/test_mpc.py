"""wbc.mpc: LQR task controller and ZMP preview control."""

import numpy as np
import pytest
from core_models import panda, panda_q

from wbc import InvalidInput, InvalidShape, TaskController, WholeBodyController
from wbc.mpc import LqrController, ZmpPreviewController
from wbc.tasks import FrameTask, PostureTask


def test_lqr_gains_match_the_double_integrator_closed_form():
    q_e, q_v, r = np.array([100.0, 400.0]), np.array([1.0, 0.0]), np.array([1.0, 4.0])
    ctrl = LqrController(2, error_weight=q_e, rate_weight=q_v, effort_weight=r)
    kp = np.sqrt(q_e / r)
    np.testing.assert_allclose(ctrl.kp, kp, rtol=1e-9)
    np.testing.assert_allclose(ctrl.kd, np.sqrt(q_v / r + 2 * kp), rtol=1e-9)
    assert isinstance(ctrl, TaskController)
    out = ctrl(0.0, np.array([0.1, -0.2]), np.array([0.0, 1.0]), np.array([1.0, 0.0]))
    np.testing.assert_allclose(out, ctrl.kp * [0.1, -0.2] + ctrl.kd * [0.0, 1.0] + [1.0, 0.0])
    with pytest.raises(InvalidInput, match="error_weight and effort_weight must be > 0"):
        LqrController(1, error_weight=0.0)


def test_lqr_is_a_drop_in_task_controller():
    """The same frame task converges with the LQR controller in place of the default PD."""
    robot = panda()
    ctrl = WholeBodyController(robot)
    hand = FrameTask.position(
        "hand", "panda_hand_tcp", controller=LqrController(3, error_weight=1e4)
    )
    ctrl.add_task(hand)
    ctrl.add_task(PostureTask("posture", robot, kp=10.0), level=2)
    q, v = panda_q(), np.zeros(7)
    ctrl.state.update(q, v)
    target = ctrl.state.position("panda_hand_tcp") + np.array([0.05, -0.05, 0.05])
    hand.set_position_target(target)
    dt = ctrl.dt
    import pinocchio as pin

    for k in range(2000):
        res = ctrl.solve(q, v, k * dt)
        assert res.found
        v = v + res.qdd * dt
        q = pin.integrate(robot.model, q, v * dt)
    ctrl.state.update(q, v)
    assert np.linalg.norm(ctrl.state.position("panda_hand_tcp") - target) < 1e-4


def _staircase(n, N, dt):
    t = np.arange(n + N) * dt
    ref = np.zeros((n + N, 2))
    ref[:, 0] = np.where(t > 1.0, 0.1, 0.0) + np.where(t > 2.5, 0.1, 0.0)
    ref[:, 1] = np.where((t > 1.0) & (t < 2.5), 0.05, np.where(t >= 2.5, -0.05, 0.0))
    return ref


def test_zmp_preview_tracks_a_staircase_of_footsteps():
    dt, N = 0.005, 320
    ctrl = ZmpPreviewController(dt, 0.8, preview_steps=N)
    n = int(5.0 / dt)
    ref = _staircase(n, N, dt)
    errors = []
    for k in range(n):
        ctrl.step(ref[k : k + N])
        errors.append(np.abs(ctrl.zmp() - ref[k + 1]).max())
    errors = np.array(errors)
    assert np.sqrt(np.mean(errors**2)) < 0.01  # [m], the ZMP jumps only at the steps
    np.testing.assert_allclose(ctrl.x[0], [0.2, -0.05], atol=1e-5)  # CoM over the last ZMP
    np.testing.assert_allclose(ctrl.x[1:], 0.0, atol=1e-3)  # at rest: < 1 mm/s, < 1 mm/s²


def test_zmp_preview_leans_into_a_known_push_force():
    """A hand force f at height h shifts the ZMP by f h / (m g): the CoM leans against it."""
    dt, N = 0.005, 200
    mass, height, force = 30.0, 0.8, -40.0  # the table pushes the robot back with 40 N
    offset = force * height / (mass * 9.81)
    ctrl = ZmpPreviewController(dt, 0.7, preview_steps=N)
    ref = np.zeros((N, 2))
    d = np.zeros((N, 2))
    d[:, 0] = offset
    for _ in range(int(4.0 / dt)):
        ctrl.step(ref, d)
    assert ctrl.x[0, 0] == pytest.approx(-offset, abs=1e-5)  # CoM ahead of the ZMP
    assert ctrl.zmp(d[0])[0] == pytest.approx(0.0, abs=1e-5)  # the real ZMP stays on the ref


def test_zmp_preview_input_errors():
    with pytest.raises(InvalidInput, match="dt and com_height must be > 0"):
        ZmpPreviewController(0.0, 0.8)
    ctrl = ZmpPreviewController(0.01, 0.8, preview_steps=10)
    with pytest.raises(InvalidShape, match=r"zmp_reference has shape \(5, 2\), expected \(10, 2\)"):
        ctrl.step(np.zeros((5, 2)))
