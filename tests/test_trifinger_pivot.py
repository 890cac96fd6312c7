"""The level-4 cuboid stood up about its far bottom edge before a large-swing hinge lifts it."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers_trifinger import cuboid_system as _cuboid_system

from wbc.errors import InvalidInput
from wbc.trifinger.primitives import PivotReference, PoseReference

_Z = np.array([0.0, 0.0, 1.0])
CUBOID_HALF_M = np.array([0.01, 0.04, 0.01])


def _pivot_reference(duration: float = 1.2) -> PivotReference:
    point = np.array([0.02, -0.03, 0.0])
    axis = np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)
    position0 = np.array([0.05, -0.05, 0.01])
    rotation0 = pin.exp3(np.array([0.0, 0.0, 0.4]))
    angle = 1.3
    end = point + pin.exp3(axis * angle) @ (position0 - point)
    then = PoseReference(
        np.array([end, end + [0.0, 0.0, 0.03]]),
        pin.exp3(axis * angle) @ rotation0,
        pin.exp3(axis * angle) @ rotation0,
        1.0 + duration,
        0.15,
        1.5,
    )
    return PivotReference(point, axis, angle, position0, rotation0, 1.0, duration, then)


def test_pivot_reference_turns_about_its_edge_and_hands_over():
    """The centre stays at its distance from the pivot line, the reference starts at the
    start pose and, at the end of the arc, equals the next reference (no jump)."""
    ref = _pivot_reference()
    radius = np.linalg.norm(ref.arm)
    for t in np.linspace(1.0, 2.2, 25):
        r = ref(t)
        arm = r.position - ref.point
        assert abs(np.linalg.norm(arm) - radius) < 1e-12
        assert abs(arm @ ref.axis - ref.arm @ ref.axis) < 1e-12  # in its plane across the axis
    start = ref(1.0)
    np.testing.assert_allclose(start.position, ref.point + ref.arm, atol=1e-12)
    np.testing.assert_allclose(start.rotation, ref.r0, atol=1e-12)
    before, after = ref(2.2 - 1e-9), ref.then(2.2)
    np.testing.assert_allclose(before.position, after.position, atol=1e-9)
    np.testing.assert_allclose(before.rotation, after.rotation, atol=1e-8)
    np.testing.assert_allclose(before.velocity, 0.0, atol=1e-6)
    assert ref.duration == pytest.approx(1.2 + ref.then.duration)
    assert not ref.done(1.0 + ref.duration - 1e-6) and ref.done(1.0 + ref.duration)


def test_pivot_reference_rates_match_finite_differences():
    """Velocity, acceleration and angular velocity are the derivatives of the pose."""
    ref = _pivot_reference()
    h = 1e-6
    for t in (1.2, 1.5, 1.9):
        r, rp, rm = ref(t), ref(t + h), ref(t - h)
        np.testing.assert_allclose(r.velocity, (rp.position - rm.position) / (2 * h), atol=1e-6)
        np.testing.assert_allclose(r.acceleration, (rp.velocity - rm.velocity) / (2 * h), atol=1e-5)
        omega = pin.log3(rp.rotation @ rm.rotation.T) / (2 * h)
        np.testing.assert_allclose(r.angular_velocity, omega, atol=1e-6)
        assert np.linalg.norm(r.angular_velocity) > 0.1  # it does turn there


@pytest.mark.parametrize(
    "bad",
    [
        {"axis": np.zeros(3)},
        {"angle": float("nan")},
        {"duration": 0.0},
    ],
)
def test_pivot_reference_errors(bad):
    ref = _pivot_reference()
    args = {
        "point": ref.point,
        "axis": ref.axis,
        "angle": ref.angle,
        "position0": ref.point + ref.arm,
        "rotation0": ref.r0,
        "t0": 1.0,
        "duration": 1.0,
        "then": ref.then,
    }
    args.update(bad)
    with pytest.raises(InvalidInput):
        PivotReference(**args)


def test_level4_cuboid_large_swing_hinge_is_stood_up_about_its_far_bottom_edge():
    """L4 goal 51 (a training goal; the goal stands the cuboid on an end, its long axis 72
    deg from level): the goal hinge where it lies is 28 mm towards one end, so lifted at once
    it would swing ~77 deg. The pivot turns it about the bottom edge of the other end: that
    edge stays on the table (every corner stays on or above it along the turn), and at the
    end the line is straight above the centre (it hangs at rest from the line there)."""
    system, _, half = _cuboid_system(4, 51)
    system._make_primitives()
    plan = system._hinge_plan
    assert plan is not None and system.primitives[0].kind == "goal"
    system.plan = plan
    pivot = system._pivot()
    assert pivot is not None
    point, axis, angle, duration = pivot
    assert np.degrees(angle) > 60.0 and duration > 0.5
    est = system.estimator.estimate
    assert abs(point[2]) < 1e-6  # on the table
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])
    corners = est.position + (signs * half) @ est.rotation.T
    pinned = np.linalg.norm(np.cross(corners - point, axis), axis=1) < 1e-9
    assert pinned.sum() == 2  # the pivot line is an edge of the box
    for a in np.linspace(0.0, angle, 12):
        turned = point + (corners - point) @ pin.exp3(axis * a).T
        assert turned[:, 2].min() > -1e-9
        np.testing.assert_allclose(turned[pinned], corners[pinned], atol=1e-12)
    line = plan.points_local.mean(axis=0)
    line[int(np.argmax(np.abs(plan.normals_local[0])))] = 0.0
    up = pin.exp3(axis * angle) @ est.rotation @ line
    np.testing.assert_allclose(up / np.linalg.norm(up), _Z, atol=1e-9)
    system.pivot = False
    assert system._pivot() is None


def test_level4_cuboid_small_swing_hinge_is_lifted_at_once():
    """L4 goal 45 (a training goal): its goal hinge swings the cuboid little as it comes off
    the table: no pivot."""
    system, _, _ = _cuboid_system(4, 45)
    system._make_primitives()
    assert system._hinge_plan is not None
    system.plan = system._hinge_plan
    assert system._pivot() is None


def test_level4_cuboid_hung_far_below_its_tips_is_not_taken_for_dropped():
    """L4 goal 51 for 7 s: stood up about its edge, then lifted and carried, it hangs with
    its centre ~29 mm below the tips' centre, at 6.2 s further than the 30 mm the camera
    check allowed around that centre (measured from there, without the pivot, it was
    "dropped" four times while held). The check now allows for the grasp's offset: no drop,
    the tips feel it all the while, it is lifted."""
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.episode import EpisodeConfig, run_episode

    task = goal_set(4, 52, half_sizes_m=CUBOID_HALF_M)[51]
    seen = {"gap": 0.0, "touch": np.inf, "z": 0.0}

    def record(t, plant, system):
        if system.state != "goal" or system.fsm.time_in_state(t) < 0.2:
            return
        f = list(system.plan.fingers)
        position, _ = plant.object_pose("object")
        gap = np.linalg.norm(position - system.tips[f].mean(axis=0))
        seen["gap"] = max(seen["gap"], gap)
        seen["touch"] = min(seen["touch"], float(np.max(system.touch[f])))
        seen["z"] = max(seen["z"], float(position[2]))

    config = EpisodeConfig(object="cuboid", seconds=7.0, stop_when_held=False, record=False)
    result = run_episode(task, config, on_tick=record)
    assert not any("dropped" in e for e in result.events), result.events
    assert [h.dst for h in result.history] == ["reset", "align", "lower", "into", "goal"]
    assert seen["gap"] > 0.03, seen  # beyond the old check's reach
    assert seen["touch"] > 0.3, seen  # N: held all the while
    assert seen["z"] > 0.05, seen  # lifted


def test_level4_cuboid_failed_hinge_is_not_planned_again():
    """A goal hinge that failed in this episode is passed over the next time (L4 goal 51's
    first hinge), the same grasp within 3 mm too; with avoid_failed off it is planned again.
    A failure is remembered by the plan before the roll compensation."""
    from dataclasses import replace

    system, _, _ = _cuboid_system(4, 51)
    planned, first = system._cuboid_hinge()
    assert not system._failed(planned)
    system._failed_plans.append(replace(planned, points_local=planned.points_local + 0.002))
    assert system._failed(planned)
    again = system._cuboid_hinge()
    again = None if again is None else again[1]
    assert again is None or not (
        again.fingers == first.fingers and np.allclose(again.points_local, first.points_local)
    )
    system.avoid_failed = False
    _, same = system._cuboid_hinge()
    assert same.fingers == first.fingers
    np.testing.assert_allclose(same.points_local, first.points_local)


def test_level4_cuboid_hinge_that_failed_in_the_episode_is_remembered():
    """L4 goal 33 (held out) for 10.3 s: after a roll, its goal hinge puts a tip on the top
    edge and the QP has no solution at once (9.8 s); that plan is remembered and the next
    plan is another (before: the same hinge four times, failing each time). Plans are
    remembered and compared before the roll compensation."""
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.episode import EpisodeConfig, run_episode

    task = goal_set(4, 34, half_sizes_m=CUBOID_HALF_M)[33]
    plans = []

    def record(t, plant, system):
        if system.state == "align" and (not plans or plans[-1][1] is not system.plan):
            plans.append((t, system.plan, system._hinge_planned or system.plan, system))

    config = EpisodeConfig(object="cuboid", seconds=10.3, stop_when_held=False, record=False)
    result = run_episode(task, config, on_tick=record)
    failures = [h for h in result.history if h.reason.startswith("fail")]
    assert len(failures) == 1 and failures[0].src == "goal", result.history
    system = plans[-1][3]
    (failed,) = system._failed_plans
    before = [(taken, p) for t, taken, p, _ in plans if t < failures[0].t]
    after = [p for t, _, p, _ in plans if t > failures[0].t]
    assert before[-1][1] is failed and after
    # the hinge that failed was compensated: its contacts as taken are not those remembered
    assert np.max(np.abs(before[-1][0].points_local - failed.points_local)) > 1e-3
    assert not (
        after[0].fingers == failed.fingers
        and np.allclose(after[0].points_local, failed.points_local, atol=0.003)
    )
