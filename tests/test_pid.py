"""PID: P response, integral, anti-windup, error clipping, disturbance rejection, validation."""

import numpy as np
import pytest

from wbc.control import PD, TaskController
from wbc.errors import InvalidInput, InvalidShape
from wbc.pid import PANDA_INSERTION_LIMITS, PID, ClippedIntegral


def test_is_a_task_controller():
    assert isinstance(PID(1.0, dim=2), TaskController)


def test_pure_p_response():
    pid = PID([2.0, 3.0, 4.0], ki=0.0, kd=0.0, dim=3)
    e = np.array([0.1, -0.2, 0.5])
    np.testing.assert_allclose(pid(0.0, e, np.ones(3)), [0.2, -0.6, 2.0])
    ff = np.array([1.0, 0.0, -1.0])
    np.testing.assert_allclose(pid(0.1, e, np.zeros(3), ff), [1.2, -0.6, 1.0])


def test_default_kd_is_critical_for_unit_mass():
    pid = PID([4.0, 100.0], dim=2)
    np.testing.assert_allclose(pid.kd, [4.0, 20.0])
    np.testing.assert_allclose(pid(0.0, np.zeros(2), np.array([1.0, -1.0])), [4.0, -20.0])


def test_integral_of_constant_error_is_exact():
    pid = PID(0.0, ki=2.0, kd=0.0, dim=2)
    e = np.array([0.3, -0.1])
    times = np.cumsum(np.full(101, 0.01)) + 5.0  # starts at 5.01 s, ends at 6.01 s
    for t in times:
        out = pid(t, e, np.zeros(2))
    duration = times[-1] - times[0]  # the first call integrates nothing
    np.testing.assert_allclose(pid.integral, e * duration, rtol=1e-12)
    np.testing.assert_allclose(out, 2.0 * e * duration, rtol=1e-12)


def test_integral_is_clipped_per_axis():
    pid = PID(0.0, ki=1.0, kd=0.0, dim=2, integral_limit=[0.5, 2.0])
    e = np.array([1.0, -1.0])
    for t in np.arange(0.0, 3.0 + 1e-9, 0.1):
        pid(t, e, np.zeros(2))
    # ∫ e dt over 3 s = [3, -3], clipped to [0.5, -2.0]
    np.testing.assert_allclose(pid.integral, [0.5, -2.0])
    # anti-windup: reversing the error leaves the clip immediately
    pid(3.1, -e, np.zeros(2))
    np.testing.assert_allclose(pid.integral, [0.4, -1.9])


def test_reset_zeroes_integral_and_first_call_integrates_nothing():
    pid = PID(0.0, ki=1.0, kd=0.0, dim=1)
    pid(0.0, np.array([1.0]), np.zeros(1))
    pid(1.0, np.array([1.0]), np.zeros(1))
    np.testing.assert_allclose(pid.integral, [1.0])
    pid.reset()
    np.testing.assert_array_equal(pid.integral, [0.0])
    # after reset the time base may restart; the first call integrates nothing
    out = pid(0.0, np.array([1.0]), np.zeros(1))
    np.testing.assert_array_equal(out, [0.0])
    pid(0.5, np.array([1.0]), np.zeros(1))
    np.testing.assert_allclose(pid.integral, [0.5])


def test_integral_property_is_a_copy():
    pid = PID(0.0, ki=1.0, dim=1)
    pid(0.0, np.ones(1), np.zeros(1))
    pid(1.0, np.ones(1), np.zeros(1))
    pid.integral[:] = 100.0
    np.testing.assert_allclose(pid.integral, [1.0])


def test_time_going_backwards_raises_and_changes_nothing():
    pid = PID(1.0, ki=1.0, dim=1)
    pid(1.0, np.ones(1), np.zeros(1))
    pid(2.0, np.ones(1), np.zeros(1))
    with pytest.raises(InvalidInput, match=r"t=1.5 s is before the previous call's t=2.0 s"):
        pid(1.5, np.ones(1), np.zeros(1))
    np.testing.assert_allclose(pid.integral, [1.0])
    pid(3.0, np.ones(1), np.zeros(1))
    np.testing.assert_allclose(pid.integral, [2.0])


def test_error_clipping_applies_to_p_and_i_not_to_rate():
    pid = PID(10.0, ki=1.0, kd=1.0, dim=2, error_limit=[0.05, np.inf])
    e = np.array([0.2, 0.2])
    pid(0.0, e, np.zeros(2))
    out = pid(1.0, e, np.array([3.0, 0.0]))
    # axis 0: 10·0.05 + 1·0.05·1 s + 1·3 ; axis 1 unclipped: 10·0.2 + 0.2
    np.testing.assert_allclose(out, [0.5 + 0.05 + 3.0, 2.0 + 0.2])
    np.testing.assert_allclose(pid.integral, [0.05, 0.2])


def _simulate_unit_mass(controller, disturbance, x_des=1.0, duration=20.0, dt=1e-3):
    """Semi-implicit Euler of x'' = a + d with a = controller(t, x_des − x, −v)."""
    x, v = 0.0, 0.0
    for i in range(int(round(duration / dt))):
        t = i * dt
        a = controller(t, np.array([x_des - x]), np.array([-v]))[0]
        v += (a + disturbance) * dt
        x += v * dt
    return x, v


def test_pid_removes_steady_state_error_under_constant_disturbance_pd_does_not():
    kp, kd, ki, d = 25.0, 10.0, 20.0, -2.0  # kd·kp > ki: closed loop stable (Routh)
    x_pd, _ = _simulate_unit_mass(PD(kp, kd, dim=1), d)
    x_pid, v_pid = _simulate_unit_mass(PID(kp, ki, kd, dim=1, integral_limit=1.0), d)
    # PD settles at e = -d/kp = 0.08 m short of the target
    assert abs((1.0 - x_pd) - (-d / kp)) < 1e-4
    # PID: no steady-state error, at rest
    assert abs(1.0 - x_pid) < 1e-4
    assert abs(v_pid) < 1e-4


def test_integral_limit_bounds_disturbance_rejection():
    kp, kd, ki, d = 25.0, 10.0, 20.0, -2.0
    # ki·limit = 1 m/s² of the 2 m/s² disturbance can be compensated: e_ss = (2 − 1)/kp
    pid = PID(kp, ki, kd, dim=1, integral_limit=0.05)
    x, _ = _simulate_unit_mass(pid, d)
    assert abs((1.0 - x) - 1.0 / kp) < 1e-4
    np.testing.assert_allclose(pid.integral, [0.05])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"kp": -1.0}, r"kp must be finite and >= 0, got \[-1. -1.\]"),
        ({"kp": np.nan}, r"kp must be finite and >= 0, got \[nan nan\]"),
        ({"kp": 1.0, "ki": [0.0, -0.5]}, r"ki must be finite and >= 0, got \[ 0.  -0.5\]"),
        ({"kp": 1.0, "kd": np.inf}, r"kd must be finite and >= 0, got \[inf inf\]"),
        ({"kp": 1.0, "integral_limit": 0.0}, r"integral_limit must be > 0 \(inf for no limit\)"),
        ({"kp": 1.0, "error_limit": -0.05}, r"error_limit must be > 0 \(inf for no limit\)"),
        ({"kp": 2000.0, "kp_max": 1000.0}, r"kp must be <= 1000.0, got \[2000. 2000.\]"),
        ({"kp": 1.0, "ki": 20.0, "ki_max": 10.0}, r"ki must be <= 10.0, got \[20. 20.\]"),
        ({"kp": 1.0, "kp_max": -5.0}, r"kp_max must be > 0 \(inf for no limit\), got \[-5. -5.\]"),
        ({"kp": 400.0, "kd_max": 30.0}, r"kd must be <= 30.0, got \[40. 40.\]"),
    ],
)
def test_bad_gains_raise(kwargs, message):
    with pytest.raises(InvalidInput, match=message):
        PID(dim=2, **kwargs)


def test_wrong_gain_length_raises_shape():
    with pytest.raises(InvalidShape, match=r"kp has shape \(3,\), expected \(2,\)"):
        PID([1.0, 2.0, 3.0], dim=2)


def test_bad_call_inputs_raise():
    pid = PID(1.0, dim=2)
    with pytest.raises(InvalidShape, match=r"error has shape \(3,\), expected \(2,\)"):
        pid(0.0, np.zeros(3), np.zeros(2))
    with pytest.raises(InvalidInput, match=r"error_rate has non-finite entries: \[ 0. nan\]"):
        pid(0.0, np.zeros(2), np.array([0.0, np.nan]))


def test_panda_preset_limits():
    pid = PID.panda_insertion([800.0] * 3 + [40.0] * 3, ki=[10.0] * 3 + [5.0] * 3)
    np.testing.assert_allclose(pid.error_limit[:3], 0.05)
    assert np.all(np.isinf(pid.error_limit[3:]))
    with pytest.raises(
        InvalidInput, match=r"kp must be <= \[1000. 1000. 1000.   50.   50.   50.\]"
    ):
        PID.panda_insertion([800.0] * 3 + [60.0] * 3)
    with pytest.raises(InvalidInput, match=r"ki must be <= \[10. 10. 10.  5.  5.  5.\]"):
        PID.panda_insertion(40.0, ki=[11.0, 0, 0, 0, 0, 0])
    # a 10 cm error on x is clipped to 5 cm: 800 N/m · 0.05 m = 40 N
    e = np.array([0.1, 0.0, 0.0, 0.2, 0.0, 0.0])
    out = PID.panda_insertion([800.0] * 3 + [40.0] * 3, kd=0.0)(0.0, e, np.zeros(6))
    np.testing.assert_allclose(out, [40.0, 0, 0, 8.0, 0, 0])
    assert PANDA_INSERTION_LIMITS.kp_max.shape == (6,)


def test_set_gains_is_validated_and_all_or_nothing():
    pid = PID(10.0, ki=1.0, kd=2.0, dim=2, kp_max=100.0)
    with pytest.raises(InvalidInput, match=r"kp must be <= 100.0, got \[200. 200.\]"):
        pid.set_gains(ki=3.0, kp=200.0)
    np.testing.assert_array_equal(pid.kp, [10.0, 10.0])
    np.testing.assert_array_equal(pid.ki, [1.0, 1.0])
    pid.set_gains(kp=20.0, kd=[1.0, 3.0])
    np.testing.assert_array_equal(pid.kp, [20.0, 20.0])
    np.testing.assert_array_equal(pid.kd, [1.0, 3.0])
    np.testing.assert_array_equal(pid.ki, [1.0, 1.0])


def test_changing_ki_does_not_make_output_jump():
    pid = PID(5.0, ki=2.0, kd=1.0, dim=2, integral_limit=10.0)
    e, e_rate = np.array([0.4, -0.2]), np.array([0.1, 0.3])
    for t in np.arange(0.0, 2.0 + 1e-9, 0.01):
        pid(t, e, e_rate)
    before = pid(2.0, e, e_rate)  # same t: integrates nothing
    pid.set_gains(ki=[4.0, 0.5])
    after = pid(2.0, e, e_rate)
    np.testing.assert_allclose(after, before, rtol=1e-12)
    # e_I was rescaled by ki_old / ki_new
    np.testing.assert_allclose(pid.integral, e * 2.0 * np.array([2.0 / 4.0, 2.0 / 0.5]))
    # ki = 0 removes the term: the output drops by exactly the integral term
    term = pid.ki * pid.integral
    pid.set_gains(ki=0.0)
    np.testing.assert_allclose(pid(2.0, e, e_rate), after - term, rtol=1e-12)


def test_clipped_integral_rescale_respects_limit():
    integ = ClippedIntegral(2, limit=1.0)
    integ.update(0.0, np.zeros(2))
    integ.update(1.0, np.array([0.8, -0.8]))
    integ.rescale(np.array([2.0, 0.5]))
    np.testing.assert_allclose(integ.value, [1.0, -0.4])
