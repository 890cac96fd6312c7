"""The cuboid hung from two fingertips swings about the line through them: the swing's state
(``swing_state``), the gains that damp it (``swing_gains``), the estimator's swing rate from
the camera (``ObjectEstimator(swing_rate=True)``), and the damping in the grasp QP."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.errors import InvalidInput
from wbc.trifinger.estimator import ObjectEstimator
from wbc.trifinger.hinge import swing_gains, swing_state

MASS_KG = 0.016  # the cuboid
INERTIA_KGM2 = 9.1e-6  # about a short axis


def _linear_model(mass, inertia, length, gravity):
    """x, ẋ, θ, θ̇ of an object hung ``length`` below a line, a force F at the line."""
    A = np.zeros((4, 4))
    A[0, 1] = A[2, 3] = 1.0
    A[3, 2] = -mass * gravity * length / inertia
    B = np.array([[0.0], [1.0 / mass], [0.0], [length / inertia]])
    return A, B


@pytest.mark.parametrize("length_m", [0.003, 0.007, 0.012, 0.03])
def test_swing_gains_place_the_pd_poles_and_damp_the_swing(length_m):
    """Closed with the gains, the linear model's poles are the position PD's (s² + kd s + kp)
    and the swing's at damping 0.4 and its natural frequency; the PD alone leaves the swing
    on the imaginary axis. K[0] is m kp."""
    kp, kd, zeta = 80.0, 16.0, 0.4
    A, B = _linear_model(MASS_KG, INERTIA_KGM2, length_m, 9.81)
    K = swing_gains(MASS_KG, INERTIA_KGM2, length_m, 9.81, kp, kd, zeta)
    assert K.shape == (4,)
    assert K[0] == pytest.approx(MASS_KG * kp, rel=1e-9)
    w = np.sqrt(MASS_KG * 9.81 * length_m / INERTIA_KGM2)
    want = np.r_[np.roots([1.0, kd, kp]), np.roots([1.0, 2 * zeta * w, w * w])]
    got = np.linalg.eigvals(A - B @ K[None, :])
    np.testing.assert_allclose(np.sort_complex(got), np.sort_complex(want), rtol=1e-6, atol=1e-6)
    pd = np.zeros((1, 4))
    pd[0, :2] = MASS_KG * kp, MASS_KG * kd
    undamped = np.abs(np.linalg.eigvals(A - B @ pd).real) < 1e-9
    assert undamped.sum() == 2  # the swing's pair, ±jω


def test_swing_gains_damp_a_swing_that_the_pd_leaves_going():
    """The linear model from a 7.5 deg swing at rest, 3 s (Euler, 0.1 ms): with the gains the
    swing is below 0.5 deg after 1 s and the centre back within 0.1 mm at 3 s; with the PD
    alone it still swings by 7 deg at 3 s."""
    length = 0.007
    A, B = _linear_model(MASS_KG, INERTIA_KGM2, length, 9.81)
    K = swing_gains(MASS_KG, INERTIA_KGM2, length, 9.81, 80.0, 16.0)
    pd = np.array([MASS_KG * 80.0, MASS_KG * 16.0, 0.0, 0.0])
    for gains, damped in ((K, True), (pd, False)):
        x = np.array([0.0, 0.0, np.radians(7.5), 0.0])
        closed = A - B @ gains[None, :]
        swing = []
        for _ in range(30000):
            x = x + 1e-4 * (closed @ x)
            swing.append(abs(x[2]))
        swing = np.degrees(np.array(swing))
        if damped:
            assert swing[10000:].max() < 0.5
            assert abs(x[0]) < 1e-4
        else:
            assert swing[-5000:].max() > 7.0


@pytest.mark.parametrize(
    "bad",
    [
        {"mass_kg": 0.0},
        {"inertia_kgm2": -1e-6},
        {"length_m": float("nan")},
        {"gravity_mps2": 0.0},
        {"damping_ratio": 0.0},
        {"damping_ratio": 1.5},
    ],
)
def test_swing_gains_refuse_bad_input(bad):
    args = {
        "mass_kg": MASS_KG,
        "inertia_kgm2": INERTIA_KGM2,
        "length_m": 0.007,
        "gravity_mps2": 9.81,
        "kp": 80.0,
        "kd": 16.0,
    }
    args.update(bad)
    with pytest.raises(InvalidInput, match=next(iter(bad))):
        swing_gains(**args)


def test_swing_state_of_a_hung_object():
    """A line along y tilted 20 deg up, the centre 7 mm below it turned 10 deg about it: θ is
    10 deg, l 7 mm, g⊥ g cos 20°, u horizontal and across the line; a force along u at the
    line turns it by +θ about d (its moment about the centre is +l F along d). A vertical
    line, or the centre on the line: None."""
    tilt = np.radians(20.0)
    d = np.array([0.0, np.cos(tilt), np.sin(tilt)])
    mid = np.array([0.02, -0.01, 0.08])
    tips = np.array([mid - 0.02 * d, mid + 0.02 * d])
    down = -(np.array([0.0, 0.0, 1.0]) - np.sin(tilt) * d)
    down /= np.linalg.norm(down)
    theta = np.radians(10.0)
    r = 0.007 * (pin.exp3(d * theta) @ down)
    omega = np.array([0.3, -0.2, 0.1])
    u, th, th_rate, length, line, g_across = swing_state(mid + r, tips, omega)
    assert th == pytest.approx(theta, abs=1e-9)
    assert length == pytest.approx(0.007, abs=1e-12)
    assert g_across == pytest.approx(9.81 * np.cos(tilt), rel=1e-9)
    assert th_rate == pytest.approx(omega @ d, abs=1e-12)
    np.testing.assert_allclose(line, d, atol=1e-12)
    assert abs(u[2]) < 1e-12 and abs(u @ d) < 1e-12 and np.linalg.norm(u) == pytest.approx(1.0)
    # hanging straight down (θ = 0), a force F along u at the line: moment +l F about d
    r0 = 0.007 * down
    moment = np.cross(-r0, 1.0 * u)  # about the centre, the force at the line
    assert moment @ d == pytest.approx(0.007, rel=1e-9)
    vertical = np.array([mid, mid + [0.0, 0.0, 0.04]])
    assert swing_state(mid + [0.007, 0.0, 0.0], vertical, omega) is None
    assert swing_state(mid + 1e-4 * down, tips, omega) is None


def _hung(swing_rate: bool, **options):
    """An estimator grasping an object with two tips on a line along x (world)."""
    est = ObjectEstimator(1.0, swing_rate=swing_rate, **options)
    tips = np.array([[-0.02, 0.0, 0.08], [0.02, 0.0, 0.08], [0.1, 0.1, 0.2]])
    centre = np.array([0.0, 0.0, 0.073])
    est.update(0.0, (centre, np.array([1.0, 0.0, 0.0, 0.0]), 0.0), tips, np.zeros((3, 3)))
    est.set_grasp((0, 1), tips, 0.0)
    return est, tips, centre


def _quat(rotation):
    q = pin.Quaternion(rotation)
    return np.array([q.w, q.x, q.y, q.z])


@pytest.mark.parametrize("swing_rate", [True, False])
def test_estimator_swing_rate_is_the_cameras_turn_about_the_line(swing_rate):
    """Fresh samples every 1 ms of the object turning at 2 rad/s about the line through the
    tips (the tips still): with swing_rate the estimate's angular velocity is 2 rad/s along
    the line; without, zero (two tips do not see it)."""
    est, tips, centre = _hung(swing_rate)
    x = np.array([1.0, 0.0, 0.0])
    for k in range(1, 6):
        t = 1e-3 * k
        rotation = pin.exp3(x * 2.0 * t)
        e = est.update(t, (centre, _quat(rotation), t), tips, np.zeros((3, 3)))
    want = np.array([2.0, 0.0, 0.0]) if swing_rate else np.zeros(3)
    np.testing.assert_allclose(e.angular_velocity, want, atol=1e-6)


def test_estimator_swing_rate_ignores_old_or_sparse_samples():
    """Samples 90 ms old (the noisy camera), or 100 ms apart: no swing rate."""
    x = np.array([1.0, 0.0, 0.0])
    for age, step in ((0.09, 1e-3), (0.0, 0.1)):
        est, tips, centre = _hung(True)
        for k in range(1, 6):
            t = 0.2 + step * k
            stamp = t - age
            rotation = pin.exp3(x * 2.0 * stamp)
            e = est.update(t, (centre, _quat(rotation), stamp), tips, np.zeros((3, 3)))
        np.testing.assert_allclose(e.angular_velocity, np.zeros(3), atol=1e-12)


def test_estimator_swing_rate_interval_must_be_positive():
    with pytest.raises(InvalidInput, match="swing_rate_max_dt_s"):
        ObjectEstimator(1.0, swing_rate=True, swing_rate_max_dt_s=0.0)


def _hold_swing_deg(
    goal: int, seconds: float, damping: bool | None, free_moment: bool | None = None
) -> float:
    """Cuboid L4 ``goal``, nudges off: the range (peak to peak, deg) of its angle about the
    hinge line over 0.5-1.5 s after it hangs at the goal (the goal hinge's reference over),
    in an episode of ``seconds`` [s];
    ``damping`` (the system's ``swing_damping``) and ``free_moment`` (the controller's
    ``swing_free_moment``) None: the defaults."""
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.episode import EpisodeConfig, make_scene, run_episode

    scene = make_scene("cuboid")
    half = 0.5 * np.array(scene.params["cuboid_size_m"])
    task = goal_set(4, goal + 1, half_sizes_m=half)[goal]
    goal_rotation = pin.Quaternion(*task.goal.quaternion).toRotationMatrix()
    hung = {"t": None, "angles": []}

    def watch(t, plant, system):
        if damping is not None:
            system.swing_damping = damping
        if free_moment is not None:
            system.ctrl.swing_free_moment = free_moment
        system.nudge = False
        at_goal = (
            system.state == "goal"
            and len(system.ctrl.fingers) == 2
            and system._current_primitive().kind == "goal"
            and system._ref.done(t)
        )
        if at_goal and hung["t"] is None:
            hung["t"] = t
        if hung["t"] is not None and hung["t"] + 0.5 <= t <= hung["t"] + 1.5:
            assert at_goal, (t, system.state)  # still hung from the same two
            _, quat = plant.object_pose("object")
            rotation = pin.Quaternion(*quat).toRotationMatrix()
            f = list(system.ctrl.fingers)
            d = system.tips[f[1]] - system.tips[f[0]]
            error = pin.log3(goal_rotation @ rotation.T)
            hung["angles"].append(float(error @ d) / float(np.linalg.norm(d)))

    config = EpisodeConfig(object="cuboid", seconds=seconds, stop_when_held=False, record=False)
    run_episode(task, config, on_tick=watch)
    assert len(hung["angles"]) > 990, hung["t"]  # the whole second
    return float(np.degrees(np.ptp(hung["angles"])))


def test_hung_cuboid_swing_is_damped_at_the_goal():
    """Fresh L4 goal 560, hung at the goal from 8.66 s: with swing_damping (on at level 4 by
    default since session 31) its swing about the hinge line over 0.5-1.5 s from then is
    0.49 deg peak to peak, without it 2.2 deg (the position PID leaves the swing undamped;
    two point contacts have no torsional friction). (L4 goal 13 showed it before, 0.24
    against 18 deg; the episode has changed since and no longer swings without it.)"""
    damped, undamped = _hold_swing_deg(560, 10.2, None), _hold_swing_deg(560, 10.2, False)
    assert damped < 1.0 and undamped > 1.5, (damped, undamped)


def test_swing_damping_force_is_not_traded_against_a_moment_about_the_line():
    """Fresh L4 goal 509, hung at the goal from 12.34 s at a 31 mm swing length: asked for no
    moment about the hinge line, the wrench task pinned the tips' total force through the
    cuboid's centre (with the tips on the line that moment is set by the total force), and
    the QP's force across the line followed the swing angle (+30 mN for +16 asked) instead
    of damping it: 23 deg peak to peak over 0.5-1.5 s from then (38 deg undamped). Without
    that row (``swing_free_moment``; off by default, see there) the QP realises the damping
    force and the swing is gone: 0.9 deg."""
    free = _hold_swing_deg(509, 13.9, None, free_moment=True)
    pinned = _hold_swing_deg(509, 13.9, None)
    assert free < 2.0 and pinned > 10.0, (free, pinned)
