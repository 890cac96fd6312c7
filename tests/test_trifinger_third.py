"""The level-4 cuboid hung at the goal: the nudging fingertip joins the grasp QP (three
contacts), and the controller's add_finger behind it."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.errors import InvalidInput
from wbc.trifinger.controller import Gains, TriFingerController
from wbc.trifinger.episode import make_scene
from wbc.trifinger.hinge import NUDGE_CLEARANCE_M, NUDGE_WORSE_RAD, Nudge

HALF_M = np.array([0.01, 0.04, 0.01])  # the cuboid: long axis = body y
_X = np.array([1.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def scene():
    return make_scene("cuboid")


def _held(scene) -> TriFingerController:
    """The cuboid's controller holding it with fingers 1 and 2 on its ±x faces, coupled,
    with a position error integral that is not zero."""
    ctrl = TriFingerController(scene, gains=Gains.cuboid(4))
    ctrl.grasp((1, 2), np.array([_X, -_X]))
    ctrl.couple()
    ctrl.object_pid(0.0, np.full(3, 0.01), np.zeros(3), np.zeros(3))
    ctrl.object_pid(0.5, np.full(3, 0.01), np.zeros(3), np.zeros(3))
    return ctrl


def test_add_finger_keeps_the_grasp_and_integrals(scene):
    """The third contact joins with its normal, the others keep theirs, the coupling covers
    all three, the position integral is kept, the orientation integral takes the joined
    gain and the new contact the joined minimum normal force; the next grasp starts from
    zero again, with the usual minimum. With rescue_joined the joined grasp's QP has the
    rescue solver, until the next release."""
    ctrl = _held(scene)
    assert ctrl.wbc.rescue_solver is None
    assert ctrl.wbc.retry_regularization is None  # two hold: no retry
    integral = ctrl.object_pid._integral.value
    assert np.all(integral > 0.0)
    ctrl.add_finger(0, np.array([0.0, 0.0, 1.0]))
    assert ctrl.fingers == (1, 2, 0)
    assert list(ctrl.wbc.contacts) == ["contact1", "contact2", "contact0"]
    np.testing.assert_allclose(ctrl.contacts[1].normal, _X)
    np.testing.assert_allclose(ctrl.contacts[2].normal, -_X)
    np.testing.assert_allclose(ctrl.contacts[0].normal, [0.0, 0.0, 1.0])
    assert ctrl.coupling_task is not None and len(ctrl.coupling_task.contacts) == 3
    np.testing.assert_allclose(ctrl.object_pid._integral.value, integral)  # kept
    g = ctrl.gains
    assert g.rotation_ki == 0.0 and ctrl.rotation_ki == g.joined_rotation_ki > 0.0
    np.testing.assert_allclose(ctrl.rotation_integral.limit, g.joined_rotation_integral_limit_rads)
    # the joined contact may push as lightly as the hung cuboid's balance needs
    assert ctrl.contacts[0].min_normal_force == g.joined_min_normal_force_N < g.min_normal_force_N
    assert ctrl.contacts[1].min_normal_force == ctrl.contacts[2].min_normal_force
    assert ctrl.contacts[1].min_normal_force == g.min_normal_force_N

    assert ctrl.wbc.rescue_solver is None  # rescue_joined is off by default
    # the regularised retry is on once three hold (default 1e-4); the ticks' own ε as built
    assert g.joined_retry_regularization == 1e-4
    assert ctrl.wbc.retry_regularization == g.joined_retry_regularization
    assert ctrl.wbc.regularization == 1e-6
    ctrl.release()
    assert ctrl.wbc.retry_regularization is None  # released: no retry
    ctrl.rescue_joined = True
    ctrl.gains = g.replace(joined_retry_regularization=3e-4)
    ctrl.grasp((1, 2), np.array([_X, -_X]))
    assert ctrl.wbc.retry_regularization is None  # only once three hold
    ctrl.add_finger(0, np.array([0.0, 0.0, 1.0]))
    assert ctrl.wbc.rescue_solver == "daqp" and ctrl.wbc.retry_regularization == 3e-4
    ctrl.release()
    assert ctrl.wbc.rescue_solver is None and ctrl.wbc.retry_regularization is None
    assert ctrl.wbc.regularization == 1e-6
    ctrl.gains = g.replace(joined_retry_regularization=None)
    ctrl.grasp((1, 2), np.array([_X, -_X]))
    ctrl.add_finger(0, np.array([0.0, 0.0, 1.0]))
    assert ctrl.wbc.retry_regularization is None  # switched off
    ctrl.gains = g

    # a new grasp starts from zero
    ctrl.grasp((0, 1), np.array([_X, -_X]))
    np.testing.assert_allclose(ctrl.object_pid._integral.value, 0.0)
    assert ctrl.contacts[0].min_normal_force == g.min_normal_force_N
    assert ctrl.wbc.rescue_solver is None  # as built (rescue=False)
    assert ctrl.rotation_ki == g.rotation_ki
    np.testing.assert_allclose(ctrl.rotation_integral.limit, g.rotation_integral_limit_rads)


def test_add_finger_starts_the_new_tasks_from_the_ticks_references(scene):
    """The finger joins after the tick's set_grasp_references: the tasks rebuilt for three
    contacts carry that tick's object centre, wrench command and object state (new, they
    sat at the world origin with a zero wrench for that tick)."""
    from types import SimpleNamespace

    ctrl = _held(scene)
    rotation = pin.exp3(np.array([0.1, -0.2, 0.3]))
    estimate = SimpleNamespace(
        position=np.array([0.02, -0.03, 0.07]),
        rotation=rotation,
        velocity=np.array([0.01, 0.0, -0.02]),
        angular_velocity=np.array([0.0, 0.4, -0.1]),
    )
    reference = SimpleNamespace(
        position=estimate.position + 0.005,
        rotation=rotation,
        velocity=np.zeros(3),
        acceleration=np.zeros(3),
        angular_velocity=np.zeros(3),
        angular_acceleration=np.zeros(3),
    )
    tips = estimate.position + np.array([[0.0195, 0.0, 0.0], [-0.0195, 0.0, 0.0]]) @ rotation.T
    ctrl.set_grasp_references(0.5, estimate, reference, tips, np.array([_X, -_X]) @ rotation.T)
    wrench = ctrl.wrench_task.target.copy()
    assert np.linalg.norm(wrench) > 0.1  # gravity on the 16 g cuboid at least
    ctrl.add_finger(0, rotation @ np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(ctrl.wrench_task.target, wrench)
    np.testing.assert_allclose(ctrl.wrench_task.center, estimate.position)
    np.testing.assert_allclose(ctrl.squeeze_task.center, estimate.position)
    ct = ctrl.coupling_task
    np.testing.assert_allclose(ct.center, estimate.position)
    np.testing.assert_allclose(ct.rotation, rotation)
    np.testing.assert_allclose(ct.omega, estimate.angular_velocity)


def test_add_finger_rejects_bad_fingers_and_changes_nothing(scene):
    ctrl = TriFingerController(scene, gains=Gains.cuboid(4))
    with pytest.raises(InvalidInput, match="grasp to add to"):
        ctrl.add_finger(0, _X)
    assert ctrl.fingers == () and len(ctrl.wbc.contacts) == 0
    ctrl = _held(scene)
    for bad in (1, 3, -1):
        with pytest.raises(InvalidInput, match="not in the grasp"):
            ctrl.add_finger(bad, _X)
    assert ctrl.fingers == (1, 2) and len(ctrl.wbc.contacts) == 2
    assert ctrl.rotation_ki == ctrl.gains.rotation_ki


def _pressing_nudge() -> tuple[Nudge, np.ndarray, np.ndarray, np.ndarray]:
    rotation = pin.exp3(np.array([0.0, 0.0, 0.3]))
    position = np.array([0.02, -0.03, 0.07])
    tip = np.array([0.0, 0.6 * HALF_M[1], HALF_M[2] + 0.0095])  # over the top face
    n = np.array([0.0, 0.0, 1.0])
    tips = position + np.array([[0.0195, 0.0, 0.005], [-0.0195, 0.0, 0.005]]) @ rotation.T
    d = (tips[1] - tips[0]) / np.linalg.norm(tips[1] - tips[0])
    hinge = (0.3, d, tips.mean(axis=0))
    nudge = Nudge.plan(
        tip, n, position, rotation, HALF_M, hinge, 0.4, 0.3, 0.03, press_m=0.02,
        press_speed_mps=0.02,
    )  # fmt: skip
    return nudge, position + rotation @ tip, rotation @ n, rotation


def test_pressing_nudge_goes_into_the_face_and_is_never_given_up():
    nudge, tip_w, n_w, rotation = _pressing_nudge()
    (_, _), (pre, _), (at, _), (deep, speed) = nudge.legs
    np.testing.assert_allclose(pre, tip_w + NUDGE_CLEARANCE_M * n_w)
    np.testing.assert_allclose(at, tip_w)
    np.testing.assert_allclose(deep, tip_w - 0.02 * n_w)  # straight in, 20 mm
    assert speed == 0.02 and not nudge.give_up
    tip, t, pressing_from = tip_w + 0.05 * n_w, 0.0, None
    while t < 6.0:
        error = 0.3 + 2.0 * NUDGE_WORSE_RAD * min(t, 1.0)  # it only gets worse
        target = nudge.update(t, tip, rotation, error)
        assert target is not None
        tip = target[0].copy()
        if nudge.pressing and pressing_from is None:
            pressing_from = t
        t += 0.001
    assert not nudge.retracting and pressing_from is not None
    np.testing.assert_allclose(tip, deep, atol=1e-9)  # it stays there, pressing


def test_level4_cuboid_third_finger_joins_and_turns_it_about_the_hinge_line():
    """L4 goal 5 (evaluation set): hung at the goal 38 deg off about its hinge line, the
    resting finger comes onto a face and joins the grasp (6.6 s); at 8.5 s the cuboid is
    within 3 deg of the goal orientation (0.06 deg measured). With three_finger_hold off the
    nudge is given up (6.9 s) and the cuboid dropped (7.1 s): 65 deg off at 8.5 s."""
    from wbc.trifinger import fsm as F
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.episode import EpisodeConfig, run_episode

    task = goal_set(4, 6, half_sizes_m=HALF_M)[5]
    errors = {}
    for hold in (True, False):
        systems = []

        def record(t, plant, system, systems=systems):
            if not systems:
                system.three_finger_hold = hold  # noqa: B023 (read in this iteration)
                systems.append(system)

        config = EpisodeConfig(object="cuboid", seconds=8.5, stop_when_held=False, record=False)
        result = run_episode(task, config, on_tick=record)
        joined = [e for e in result.events if "joins the grasp" in e]
        assert bool(joined) == hold, result.events
        errors[hold] = np.degrees(result.rotation_error_rad)
        assert isinstance(systems[0], F.TriFingerSystem)
    assert errors[True] < 3.0 and errors[False] > 10.0, errors


def test_level4_cuboid_third_finger_joins_without_qp_failures():
    """L4 goal 59 (training set; the retry was found on it): the third finger joins at
    6.57 s (7.26 s with the fingertips' free motions at 0.4 m/s, before 0.6 m/s was the
    level-4 cuboid's default). From that tick on daqp cycles (fails) on the three-contact QP
    at the controller's ε 1e-6; solved again with a joined retry regularisation of 1e-4 (the
    default) every tick has a solution. After 0.3 s of such ticks in a row
    (``joined_retry_limit_s``, the default) the system goes back to Reset; with no limit the
    grasp goes on. Without the retry, ten failed ticks in a row send it back to Reset. Its
    goal hinge's contacts are compensated all or not at all (the shares (1.0,)), as when the
    retry was found; with the smaller shares (the default) the join comes later and not
    every tick after it needs the retry."""
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.episode import EpisodeConfig, run_episode

    task = goal_set(4, 60, half_sizes_m=HALF_M)[59]
    for eps, limit_s in ((1e-4, "default"), (1e-4, None), (None, "default")):
        after_join = []
        retried = []

        def record(
            t, plant, system, after_join=after_join, retried=retried, eps=eps, limit_s=limit_s
        ):
            if t < 0.0015:
                # its nudge begins 46 deg off the goal: the join gate (45 deg) would keep it out
                system.join_max_error_rad = None
                system.roll_compensation_shares = (1.0,)
                system.ctrl.gains = system.ctrl.gains.replace(joined_retry_regularization=eps)
                if limit_s is None:
                    system.joined_retry_limit_s = None
                else:
                    assert system.joined_retry_limit_s == 0.3
            if len(system.ctrl.fingers) == 3:
                after_join.append(system.result.fallback)
                retried.append(system.result.retried)

        config = EpisodeConfig(object="cuboid", seconds=7.7, stop_when_held=False, record=False)
        result = run_episode(task, config, on_tick=record)
        joins = [float(e.split(" s:")[0]) for e in result.events if "joins the grasp" in e]
        assert joins, result.events
        failed = [e for e in result.events if "QP fallback" in e]
        capped = [float(e.split(" s:")[0]) for e in result.events if "QP retried" in e]
        if eps is None:
            assert failed and sum(after_join) >= 1 and not any(retried), result.events
            continue
        # every tick after the join is solved, each by the retry
        assert len(after_join) > 290 and not any(after_join) and not failed, result.events
        assert all(retried[1:]), result.events
        if limit_s is None:
            assert not capped and result.history[-1].dst == "goal", result.events
        else:
            # 300 retried ticks in a row: back to Reset, the fingers released
            assert len(capped) == 1 and 0.29 < capped[0] - joins[0] < 0.31, result.events
            left = [h for h in result.history if h.src == "goal" and h.t >= capped[0] - 1e-3]
            assert left and left[0].dst == "reset" and left[0].t - capped[0] < 2e-3, left


@pytest.mark.parametrize(
    "name, default, what",
    [
        ("joined_retry_limit_s", 0.3, "number"),
        ("join_max_error_rad", np.radians(45.0), "angle"),
        ("endgame_s", 4.5, "time"),
        ("episode_end_s", None, "time"),
    ],
)
def test_fsm_limits_take_a_positive_number_or_none_and_name_bad_values(name, default, what):
    from wbc.trifinger.benchmark import Pose
    from wbc.trifinger.fsm import TriFingerSystem

    goal = Pose(np.array([0.0, 0.0, 0.07]), np.array([1.0, 0.0, 0.0, 0.0]))
    system = TriFingerSystem(make_scene("cuboid"), goal, 4)
    assert getattr(system, name) == (default if default is None else pytest.approx(default))
    setattr(system, name, 1)
    assert getattr(system, name) == 1.0 and isinstance(getattr(system, name), float)
    for bad in (0.0, -0.3, float("nan"), float("inf"), "0.3", True):
        with pytest.raises(InvalidInput, match=f"{name} must be a finite {what} > 0"):
            setattr(system, name, bad)
        assert getattr(system, name) == 1.0  # unchanged
    setattr(system, name, None)
    assert getattr(system, name) is None


def test_roll_compensation_shares_take_numbers_in_0_1_and_name_bad_values():
    from wbc.trifinger.benchmark import Pose
    from wbc.trifinger.fsm import TriFingerSystem

    goal = Pose(np.array([0.0, 0.0, 0.07]), np.array([1.0, 0.0, 0.0, 0.0]))
    system = TriFingerSystem(make_scene("cuboid"), goal, 4)
    assert system.roll_compensation_shares == (1.0, 0.75, 0.5, 0.25)  # the default
    system.roll_compensation_shares = [1, 0.5]
    assert system.roll_compensation_shares == (1.0, 0.5)
    for bad in ((), (1.0, 0.0), (1.5,), (float("nan"),), 0.5, "1", (True,), None):
        with pytest.raises(InvalidInput, match="roll_compensation_shares must be"):
            system.roll_compensation_shares = bad
        assert system.roll_compensation_shares == (1.0, 0.5)  # unchanged


def test_a_nudge_far_off_the_goal_does_not_join_the_grasp():
    """Fresh L4 goal 204: the goal hinge hung the cuboid ~90 deg off its goal orientation and
    the nudge's finger joined the grasp (at 7.52 s when the free fingertip motions were 0.4
    m/s; the QP failed 1.1 s later and the cuboid was dropped, 0.258). With the gate
    (``join_max_error_rad``, 45 deg by default) that nudge pushes as a stop and no finger
    joins; without it the finger joins, now at 7.08 s."""
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.episode import EpisodeConfig, run_episode

    task = goal_set(4, 205, half_sizes_m=HALF_M)[204]
    events = {}
    for gate in ("default", None):

        def configure(t, plant, system, gate=gate):
            if t < 0.0015:
                if gate is None:
                    system.join_max_error_rad = None
                else:
                    assert system.join_max_error_rad == pytest.approx(np.radians(45.0))

        config = EpisodeConfig(object="cuboid", seconds=7.7, stop_when_held=False, record=False)
        events[gate] = run_episode(task, config, on_tick=configure).events
    nudges = [e for e in events["default"] if "nudge" in e]
    assert nudges and not any("joins the grasp" in e for e in events["default"]), events
    joins = [float(e.split(" s:")[0]) for e in events[None] if "joins the grasp" in e]
    assert len(joins) == 1 and 6.98 < joins[0] < 7.18, events
