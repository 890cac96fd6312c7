"""TriFinger cuboid (two-finger grasp): the hinge above the centre of mass, the angular
velocity estimate of a two-finger grasp."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from helpers_trifinger import cuboid_system as _cuboid_system

from wbc.errors import InvalidInput
from wbc.trifinger.estimator import ObjectEstimator
from wbc.trifinger.grasp import plan_grasp

CUBOID_HALF_M = np.array([0.01, 0.04, 0.01])


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, 75.0, 140.0])
def test_two_finger_contacts_hang_the_cuboid_below_its_hinge(yaw_deg):
    """Two point contacts cannot resist a moment about the line through them: the line must
    pass above the centre of mass (by hinge_height · the face's half height: 7 mm)."""
    rotation = pin.utils.rpyToMatrix(0.0, 0.0, np.radians(yaw_deg))
    centre = np.array([0.03, -0.05, CUBOID_HALF_M[2]])
    plan = plan_grasp(CUBOID_HALF_M, centre, rotation, goal_position=[0.0, 0.0, 0.08])
    assert len(plan.fingers) == 2 and len(plan.resting) == 1
    points = centre + plan.points_local @ rotation.T
    # the contacts are on the two long faces (the ±x faces of the object)
    np.testing.assert_allclose(np.abs(plan.points_local[:, 0]), CUBOID_HALF_M[0], atol=1e-12)
    # both 7 mm above the centre, within the face
    np.testing.assert_allclose(points[:, 2] - centre[2], 0.7 * CUBOID_HALF_M[2], atol=1e-12)
    # distance of the centre of mass below the line through the contacts
    d = points[1] - points[0]
    c = centre - points[0]
    below = c - (c @ d) / (d @ d) * d
    assert below[2] < -0.006, below


def test_two_finger_grasp_without_hinge_lift_is_at_the_face_centre():
    plan = plan_grasp(CUBOID_HALF_M, np.array([0.0, 0.0, 0.05]), np.eye(3), hinge_height=0.0)
    np.testing.assert_allclose(plan.points_local[:, 2], 0.0, atol=1e-12)


def test_two_finger_angular_velocity_is_the_part_across_the_hinge():
    """Tips moving rigidly with ω: the estimate is ω minus its component along the line
    between the tips (that turn is invisible to the fingertips)."""
    est = ObjectEstimator()
    pose = (np.array([0.0, 0.0, 0.05]), np.array([1.0, 0.0, 0.0, 0.0]), 0.0)
    tips = np.array([[0.02, 0.005, 0.058], [-0.02, -0.004, 0.057], [0.1, 0.1, 0.2]])
    est.update(0.0, pose, tips, np.zeros((3, 3)))
    est.set_grasp((0, 1), tips, 0.0)
    omega = np.array([0.3, -1.2, 0.7])
    v_centre = np.array([0.01, 0.0, 0.05])
    centre = pose[0]
    velocities = v_centre + np.cross(omega, tips - centre)
    out = est.update(0.001, pose, tips, velocities)
    hinge = (tips[1] - tips[0]) / np.linalg.norm(tips[1] - tips[0])
    expected = omega - (omega @ hinge) * hinge
    np.testing.assert_allclose(out.angular_velocity, expected, atol=1e-12)
    # the object velocity follows from the tips' mean and that ω
    mid = tips[:2].mean(axis=0)
    np.testing.assert_allclose(
        out.velocity,
        velocities[:2].mean(axis=0) + np.cross(expected, out.position - mid),
        atol=1e-12,
    )


def test_hinge_height_is_only_for_elongated_objects():
    """A cube's two-finger grasp (the level-4 slide along the table) keeps its contacts at the
    face centre: the hinge lift is for the cuboid only."""
    half = np.full(3, 0.0325)
    plan = plan_grasp(half, np.array([0.0, 0.0, 0.0325]), np.eye(3), n_fingers=2)
    assert len(plan.fingers) == 2
    np.testing.assert_allclose(plan.points_local[:, 2], 0.0, atol=1e-12)


@pytest.mark.parametrize("bad", [-0.1, 0.8, float("nan")])
def test_hinge_height_outside_the_face_is_refused(bad):
    """Contacts stay within 0.7 of the face's half height: a larger hinge_height is an error,
    not silently clipped."""
    from wbc.errors import InvalidInput

    with pytest.raises(InvalidInput, match=r"hinge_height must be in \[0, 0.7\]"):
        plan_grasp(CUBOID_HALF_M, np.array([0.0, 0.0, 0.01]), np.eye(3), hinge_height=bad)


def test_cuboid_grasp_qp_is_solved_by_the_main_solver():
    """The two-finger grasp QP (the cuboid held, level-1 goal 0) is solved by the controller's
    main solver (daqp for an elongated object) on every tick, without a failed first try and
    the backup (proxsuite stopped at its iteration limit on every tick of Goal); a cube keeps
    proxsuite."""
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.controller import TriFingerController
    from wbc.trifinger.episode import EpisodeConfig, make_scene, run_episode

    assert TriFingerController(make_scene("cube")).solver == "proxsuite"
    scene = make_scene("cuboid")
    task = goal_set(1, 1, half_sizes_m=0.5 * np.array(scene.params["cuboid_size_m"]))[0]
    seen: dict[str, set[str]] = {}

    def record(t, plant, system):
        seen.setdefault(system.state, set()).update(lv.status for lv in system.result.levels)

    run_episode(task, EpisodeConfig(object="cuboid", seconds=2.2, record=False), on_tick=record)
    assert "goal" in seen, seen  # the grasp closed (at 1.67 s)
    assert set().union(*seen.values()) == {"solved"}, seen


def _reached_by_ik(system, fingers, targets) -> np.ndarray:
    """Distance [m] of each finger's tip from its target, by forward kinematics of the IK."""
    from wbc.models.trifinger import HOME_CONFIGURATION

    reach = system._finger_reach
    goal = system.home_tips.copy()
    goal[list(fingers)] = targets
    q, _ = reach.solve(HOME_CONFIGURATION, goal)
    m, d = reach.model, reach.data
    pin.framesForwardKinematics(m, d, q)
    tips = np.array([d.oMf[f].translation for f in reach.tip_frame_ids])
    return np.linalg.norm(tips[list(fingers)] - targets, axis=1)


def test_cuboid_placement_reaches_the_goal_too():
    """Level-3 goal 6 (start near the arena's +x+y edge, goal 7 cm away, 5.7 cm up): the
    placement that is best for the directions alone (fingers 1, 2) has a finger that cannot
    reach the cuboid where it lies; the reach-aware plan's contacts are reached there and,
    moved with the cuboid, at the goal (forward kinematics of the IK within 1 mm), and no
    finger is on a face turned away from it."""
    from wbc.trifinger.grasp import finger_directions

    system, task, half = _cuboid_system(3, 6)
    start, goal = task.start.position, task.goal.position
    rotation = system.estimator.estimate.rotation
    plain = plan_grasp(half, start, rotation, goal_position=goal)
    plan = system._two_finger_plan(start, goal, system._reach_now)
    assert plan.unreachable == 0 and plan.fingers != plain.fingers, (plan, plain)
    for p in (start, goal):
        assert np.all(_reached_by_ik(system, plan.fingers, plan.tips_world(p, rotation)) < 1e-3)
    assert np.any(_reached_by_ik(system, plain.fingers, plain.tips_world(start, rotation)) > 0.01)
    facing = np.sum(
        plan.normals_world(rotation)[:, :2] * finger_directions(start)[list(plan.fingers)], axis=1
    )
    assert np.all(facing > 0.0), facing


def test_cuboid_out_of_reach_goal_is_carried_to_a_reachable_point_first():
    """Level-1 goal 1 (start at the arena's -x edge, goal 21 cm away at the other side): no
    pair of fingers reaches the cuboid at both; the carry goes to a point on the table that
    a pair reaches from the start (and 2 cm past), and from which a pair reaches the goal
    (forward kinematics of the IK within 1 mm at every end)."""
    system, task, _ = _cuboid_system(1, 1)
    start, goal = task.start.position, task.goal.position
    rotation = system.estimator.estimate.rotation
    assert system._two_finger_plan(start, goal, system._reach_now).unreachable > 0
    found = system._cuboid_via(turns=True)
    assert found is not None
    via, yaw = found
    assert yaw == 0.0  # a point is found with the cuboid turned as it is
    assert abs(via[2] - start[2]) < 1e-12 and np.linalg.norm(via[:2]) <= 0.08 + 1e-9
    first = system._two_finger_plan(start, via, system._reach_now, 0.02)
    second = system._two_finger_plan(via, goal, system._reach_fn(via, move_end=True))
    assert first.unreachable == 0 and second.unreachable == 0
    for plan, ends in ((first, (start, via)), (second, (via, goal))):
        for p in ends:
            assert np.all(_reached_by_ik(system, plan.fingers, plan.tips_world(p, rotation)) < 1e-3)
    # the primitives: carry to that point, put down, then the goal
    system._make_primitives()
    assert [p.kind for p in system.primitives] == ["carry", "goal"]
    np.testing.assert_allclose(system.primitives[0].position, via)


def test_cuboid_is_turned_on_the_carry_when_no_point_works_as_it_is():
    """Level-3 goal 15 (goal at (-0.081, 0.108, 0.046), in front of finger 1's base): no pair
    of fingers reaches the cuboid here and at the goal, and no intermediate point works with
    the cuboid turned as it is (before, it was carried straight there with finger 1 out of
    reach and stopped 11 mm short: 0.030). Turned about the vertical on the carry to an
    intermediate point, a pair reaches it at every end (forward kinematics of the IK within
    1 mm), and the episode ends at the goal."""
    from wbc.trifinger.episode import EpisodeConfig, run_episode
    from wbc.trifinger.fsm import _VIA_YAWS_RAD

    system, task, _ = _cuboid_system(3, 15)
    start, goal = task.start.position, task.goal.position
    rotation = system.estimator.estimate.rotation
    assert system._two_finger_plan(start, goal, system._reach_now).unreachable > 0
    assert system._cuboid_via() is None  # not as it is turned now
    via, yaw = system._cuboid_via(turns=True)
    assert yaw != 0.0 and np.any(np.isclose(yaw, _VIA_YAWS_RAD))
    turned = pin.exp3(np.array([0.0, 0.0, yaw])) @ rotation
    first = system._two_finger_plan(start, via, system._reach_now, 0.02, end_rotation=turned)
    second = system._two_finger_plan(
        via,
        goal,
        system._reach_fn(via, turned, move_end=True),
        start_rotation=turned,
        end_rotation=turned,
    )
    assert first.unreachable == 0 and second.unreachable == 0
    for plan, ends in (
        (first, ((start, rotation), (via, turned))),
        (second, ((via, turned), (goal, turned))),
    ):
        for p, r in ends:
            assert np.all(_reached_by_ik(system, plan.fingers, plan.tips_world(p, r)) < 1e-3)
    system._make_primitives()
    assert [p.kind for p in system.primitives] == ["carry", "goal"]
    np.testing.assert_allclose(system.primitives[0].position, via)
    np.testing.assert_allclose(system.primitives[0].rotation, turned, atol=1e-12)
    # the episode, until held at the goal within the level's target cost (0.002)
    config = EpisodeConfig(object="cuboid", seconds=15.0, record=False)
    result = run_episode(task, config)
    assert result.cost <= 0.002 and result.success, (result.cost, result.events)


def test_plan_grasp_takes_the_faces_of_pair_axis():
    """Two fingers with ``pair_axis``: the faces of that body axis (the cuboid's end faces,
    axis 1), not the long faces; bad axes are refused with the valid choices named."""
    from wbc.errors import InvalidInput

    rotation = np.eye(3)
    position = np.array([0.05, 0.0, 0.01])
    long_faces = plan_grasp(CUBOID_HALF_M, position, rotation)
    ends = plan_grasp(CUBOID_HALF_M, position, rotation, n_fingers=2, pair_axis=1)
    assert np.all(np.abs(long_faces.normals_local[:, 0]) == 1.0)  # the default: ±x faces
    assert np.all(np.abs(ends.normals_local[:, 1]) == 1.0)  # the end faces: ±y
    np.testing.assert_allclose(np.abs(ends.points_local[:, 1]), CUBOID_HALF_M[1])
    for bad, fingers in ((3, 2), (True, 2), (1.0, 2), (1, 3)):
        with pytest.raises(InvalidInput, match="pair_axis"):
            plan_grasp(CUBOID_HALF_M, position, rotation, n_fingers=fingers, pair_axis=bad)
    with pytest.raises(InvalidInput, match=r"not vertical; vertical pairs: \[0, 1\]"):
        plan_grasp(CUBOID_HALF_M, position, rotation, n_fingers=2, pair_axis=2)


@pytest.mark.parametrize("level, goal", [(3, 21), (2, 31)])
def test_cuboid_whose_long_faces_are_out_of_reach_is_slid_by_its_end_faces_first(level, goal):
    """Held-out goals L3 21 (the cuboid lengthwise at the arena's -x edge) and L2 31 (across
    it at +x): no pair of fingers reaches both long faces where it lies (a finger would reach
    round to the far face), so no carry helps (before, Into timed out three times: 0.466 and
    0.583). Two fingers on its end faces, reached here and at the intermediate point (forward
    kinematics of the IK within 1 mm), slide it to a point near the centre from which a pair
    reaches its long faces there and at the goal; off, the plan is the unreachable one."""
    system, task, half = _cuboid_system(level, goal)
    start, goal_p = task.start.position, task.goal.position
    rotation = system.estimator.estimate.rotation
    here = plan_grasp(
        half,
        start,
        rotation,
        tip_radius=system.ctrl.tip_radius,
        reach=system._reach_now,
        min_facing_cos=0.0,
    )
    assert here.unreachable > 0
    assert system._cuboid_via(turns=True) is None
    via = system._cuboid_slide_via()
    assert via is not None
    assert abs(via[2] - start[2]) < 1e-12 and np.linalg.norm(via[:2]) <= 0.08 + 1e-9
    slide = system._two_finger_plan(start, via, system._reach_now, 0.02, pair_axis=1)
    assert slide.unreachable == 0
    assert np.all(np.abs(slide.normals_local[:, 1]) == 1.0)  # the end faces
    for p in (start, via):
        assert np.all(_reached_by_ik(system, slide.fingers, slide.tips_world(p, rotation)) < 1e-3)
    then = system._two_finger_plan(via, goal_p, system._reach_fn(via, move_end=True))
    assert then.unreachable == 0
    system._make_primitives()
    assert [p.kind for p in system.primitives] == ["centre", "goal"]
    np.testing.assert_allclose(system.primitives[0].position, via)
    system.cuboid_slide = False
    system._make_primitives()
    assert [p.kind for p in system.primitives] == ["goal"]


def test_cuboid_slid_by_its_end_faces_reaches_the_goal():
    """L3 goal 21 as an episode: slid to the intermediate point, put down, grasped by its
    long faces and held at the goal within the level's target cost (0.002)."""
    from wbc.trifinger.episode import EpisodeConfig, run_episode

    _, task, _ = _cuboid_system(3, 21)
    result = run_episode(task, EpisodeConfig(object="cuboid", seconds=15.0, record=False))
    assert result.cost <= 0.002 and result.success, (result.cost, result.events)
    states = [h.dst for h in result.history]
    assert "place" in states  # the slide was put down before the goal grasp


def test_cuboid_hung_over_its_goal_on_the_table_is_set_down():
    """L1 goal 54: carried to its goal on the table, the cuboid hung ~14 deg tilted from the
    two-finger hinge with an edge on the table and its centre 2 mm up (0.0124 at 15 s before).
    Set down there and let go (state rest), it falls flat 4.5 mm off; seen off the goal, it is
    grasped again and held flat at the goal within the level's target cost (0.005)."""
    from wbc.trifinger.episode import EpisodeConfig, run_episode

    system, task, _ = _cuboid_system(1, 54)
    assert system.set_down
    result = run_episode(task, EpisodeConfig(object="cuboid", seconds=15.0, record=False))
    moves = [(h.src, h.dst, h.reason) for h in result.history]
    assert ("place", "rest", "set down at the goal") in moves, moves
    assert result.cost <= 0.005 and result.success, (result.cost, moves)


def test_cuboid_held_in_the_air_at_levels_1_3_has_its_swing_damped():
    """Held-out L2 goal 29 (the goal 8 cm up): without the swing damping the cuboid kept
    swinging about the hinge line (±20 deg, its centre ±3 mm) to the end (0.0064); with it
    (on at levels 1-3) it is held within the level's target cost (0.001)."""
    from wbc.trifinger.episode import EpisodeConfig, run_episode

    system, task, _ = _cuboid_system(2, 29)
    assert system.swing_damping
    result = run_episode(task, EpisodeConfig(object="cuboid", seconds=15.0, record=False))
    assert result.cost <= 0.001 and result.success, (result.cost, result.events)


def test_plan_grasp_checks_the_goal_reach_in_the_goal_orientation():
    """``reach_at_goal`` gets the contacts at ``goal_position`` in ``goal_rotation`` (default:
    the orientation now, i.e. the contacts moved along with the object)."""
    start, goal = np.array([0.02, -0.03, 0.01]), np.array([-0.05, 0.04, 0.05])
    R0 = pin.exp3(np.array([0.0, 0.0, 0.4]))
    R1 = pin.exp3(np.array([0.0, 0.0, -0.9])) @ R0
    seen = {}

    def reach(i, points):
        return np.zeros(len(np.atleast_2d(points)))

    def recorder(key):
        def reach_at_goal(i, points):
            seen.setdefault(key, []).append(np.array(points, dtype=float))
            return np.zeros(len(points))

        return reach_at_goal

    plan = plan_grasp(
        CUBOID_HALF_M, start, R0, goal_position=goal, reach=reach, reach_at_goal=recorder("same")
    )
    plan_grasp(
        CUBOID_HALF_M,
        start,
        R0,
        goal_position=goal,
        reach=reach,
        reach_at_goal=recorder("turned"),
        goal_rotation=R1,
    )
    # the same faces are checked, the contacts placed in R0 or R1 about the goal
    same, turned = seen["same"][0], seen["turned"][0]
    local_same = (same - goal) @ R0
    local_turned = (turned - goal) @ R1
    np.testing.assert_allclose(local_same, local_turned, atol=1e-12)
    assert np.max(np.linalg.norm(same - turned, axis=1)) > 0.01
    # the plan's own tips, moved with the object to the goal, are among the points checked
    tips_goal = plan.tips_world(goal, R0)
    for tip in tips_goal:
        assert np.min(np.linalg.norm(same - tip, axis=1)) < 1e-12


def test_reach_at_goal_needs_reach_and_a_goal():
    from wbc.errors import InvalidInput

    with pytest.raises(InvalidInput, match="reach_at_goal needs reach and goal_position"):
        plan_grasp(
            CUBOID_HALF_M, np.array([0.0, 0.0, 0.01]), np.eye(3), reach_at_goal=lambda i, p: p
        )


def test_cuboid_qp_fallback_while_held_goes_back_to_reset():
    """No QP solution while the cuboid is held (forced here from the first Goal tick on):
    after _FALLBACK_TICKS such ticks in a row the machine is back in Reset (it ran on the
    fallback torques for over a second before, until the drop was seen)."""
    import dataclasses

    from wbc.trifinger import fsm as fsm_module
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.episode import EpisodeConfig, make_scene, run_episode

    half = 0.5 * np.array(make_scene("cuboid").params["cuboid_size_m"])
    task = goal_set(1, 1, half_sizes_m=half)[0]
    forced: dict = {}

    def break_qp(t, plant, system):
        if system.state == "goal" and "t" not in forced:
            forced["t"] = t
            solve = system.ctrl.solve
            system.ctrl.solve = lambda *a: dataclasses.replace(solve(*a), fallback=True)

    config = EpisodeConfig(object="cuboid", seconds=3.0, stop_when_held=False)
    result = run_episode(task, config, on_tick=break_qp)
    assert "t" in forced, "the episode never reached Goal"
    back = [h for h in result.history if h.src == "goal" and h.dst == "reset"]
    assert back, result.history
    assert back[0].reason == "fail: no QP solution while holding the object"
    assert back[0].t - forced["t"] <= (fsm_module._FALLBACK_TICKS + 2) * 1e-3


def test_is_elongated_tells_the_cuboid_from_the_cube():
    """One test picks the two-finger grasp, the cuboid gains and daqp: the cuboid (8 x 2 x 2 cm,
    in any axis order) is elongated, the cube and a flat box are not."""
    from wbc.trifinger.grasp import is_elongated

    assert is_elongated(CUBOID_HALF_M)
    assert is_elongated(np.roll(CUBOID_HALF_M, 1))
    assert not is_elongated(np.full(3, 0.0325))
    assert not is_elongated([0.04, 0.04, 0.01])  # flat: the two longest halves are equal


# ---------------------------------------------------------------- level 4: hinges and rolls
Z = np.array([0.0, 0.0, 1.0])


def _random_rotation(seed: int) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=4)
    q /= np.linalg.norm(q)
    return pin.Quaternion(q[0], q[1], q[2], q[3]).toRotationMatrix()


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("axis", [0, 1])
@pytest.mark.parametrize("max_share", [None, 0.5, 1.0])
def test_hinge_offset_hangs_the_cuboid_in_the_goal_orientation(seed, axis, max_share):
    """Two point contacts on the faces ±axis, both offset by hinge_offset(goal's up): in the
    goal orientation the centre of mass lies in the vertical plane through the line between
    them, below it (gravity has no moment about the line: the only way a hinge holds it
    there), the offset within max_share (default 0.7) of the faces' half sizes and touching
    that bound along one of the face's directions."""
    from wbc.trifinger.grasp import hinge_offset

    goal = _random_rotation(seed)
    if max_share is None:
        offset, share = hinge_offset(CUBOID_HALF_M, axis, goal.T @ Z)
        max_share = 0.7
    else:
        offset, share = hinge_offset(CUBOID_HALF_M, axis, goal.T @ Z, max_share)
    if share < 0.05:
        pytest.skip("the goal's up direction is along the axis: no hinge")
    others = [i for i in range(3) if i != axis]
    assert offset[axis] == 0.0
    used = np.abs(offset[others]) / CUBOID_HALF_M[others]
    assert np.all(used <= max_share + 1e-12) and np.max(used) > max_share - 1e-12, used
    centre = np.array([0.02, -0.03, 0.08])
    e = np.eye(3)[axis] * CUBOID_HALF_M[axis]
    p1, p2 = (centre + goal @ (s * e + offset) for s in (1.0, -1.0))
    d = (p2 - p1) / np.linalg.norm(p2 - p1)
    c = centre - p1
    to_com = c - (c @ d) * d  # from the line to the centre of mass, perpendicular to it
    assert np.linalg.norm(to_com) > 0.9 * max_share * np.min(CUBOID_HALF_M[others])
    # in the vertical plane through the line (no gravity moment about it), below it
    assert abs(d @ np.cross(to_com, Z)) < 1e-12 and to_com[2] < -0.001, to_com


def test_hinge_offset_errors_and_an_up_direction_along_the_axis():
    from wbc.errors import InvalidInput
    from wbc.trifinger.grasp import hinge_offset

    offset, share = hinge_offset(CUBOID_HALF_M, 1, [0.0, 2.0, 0.0])
    assert share == 0.0 and np.all(offset == 0.0)
    with pytest.raises(InvalidInput, match="axis must be 0, 1 or 2"):
        hinge_offset(CUBOID_HALF_M, 3, Z)
    with pytest.raises(InvalidInput, match="up_local must be a nonzero 3-vector"):
        hinge_offset(CUBOID_HALF_M, 0, np.zeros(3))
    with pytest.raises(InvalidInput, match="half_sizes must be 3 positive lengths"):
        hinge_offset([0.01, -0.04, 0.01], 0, Z)
    for bad in (0.0, -0.5, 1.5, float("nan"), True, "0.5"):
        with pytest.raises(InvalidInput, match=r"max_share must be in \(0, 1\].*got"):
            hinge_offset(CUBOID_HALF_M, 0, Z, bad)


def test_long_axis_hinge_is_on_the_end_faces():
    """A turn about the long axis (y): plan_hinge_grasp(axis=1) puts the two fingers on the
    end faces, 80 mm apart along the long axis, the contacts offset within the faces and
    their tips clear of the table; the third finger rests."""
    from wbc.trifinger.grasp import hinge_offset, plan_hinge_grasp

    rotation = pin.utils.rpyToMatrix(0.0, 0.0, np.radians(35.0))
    centre = np.array([0.02, 0.01, CUBOID_HALF_M[2]])
    offset, _ = hinge_offset(CUBOID_HALF_M, 1, [1.0, 0.0, 0.6])  # the +x face comes up
    plan = plan_hinge_grasp(CUBOID_HALF_M, centre, rotation, 1, offset, tip_radius=0.01)
    assert len(plan.fingers) == 2 and len(plan.resting) == 1
    np.testing.assert_allclose(np.abs(plan.normals_local[:, 1]), 1.0)
    np.testing.assert_allclose(np.abs(plan.points_local[:, 1]), CUBOID_HALF_M[1], atol=1e-12)
    points = plan.points_local @ rotation.T + centre
    np.testing.assert_allclose(np.linalg.norm(points[0] - points[1]), 0.08, atol=1e-12)
    # the line through them is the long axis (world), shifted by the offset
    d = (points[1] - points[0]) / 0.08
    np.testing.assert_allclose(abs(d @ rotation[:, 1]), 1.0, atol=1e-12)
    np.testing.assert_allclose(plan.points_local[:, [0, 2]], [offset[[0, 2]]] * 2, atol=1e-12)
    tips = plan.tips_world(centre, rotation)
    assert np.all(tips[:, 2] > 0.01 + 0.004), tips  # the tip spheres clear the table


def test_plan_hinge_grasp_errors():
    from wbc.errors import InvalidInput
    from wbc.trifinger.grasp import plan_hinge_grasp

    pose = (CUBOID_HALF_M, np.array([0.0, 0.0, 0.01]), np.eye(3))
    with pytest.raises(InvalidInput, match="axis must be 0, 1 or 2"):
        plan_hinge_grasp(*pose, -1, np.zeros(3))
    with pytest.raises(InvalidInput, match="within the faces' half sizes"):
        plan_hinge_grasp(*pose, 1, [0.02, 0.0, 0.0])  # 2 cm off on a 2 cm wide end face
    with pytest.raises(InvalidInput, match="reach_at_goal needs reach and goal_position"):
        plan_hinge_grasp(*pose, 1, np.zeros(3), reach_at_goal=lambda i, p: p)


def test_object_wrench_free_axis_drops_the_moment_about_the_hinge():
    """object_wrench(free_axis=d): neither the angular acceleration nor the moment has a
    part along d (two point contacts cannot make it); without it they do."""
    from types import SimpleNamespace

    from wbc.trifinger.controller import Gains, TriFingerController
    from wbc.trifinger.episode import make_scene

    ctrl = TriFingerController(make_scene("cuboid"), gains=Gains.cuboid())
    est = SimpleNamespace(
        position=np.zeros(3), rotation=np.eye(3), velocity=np.zeros(3),
        angular_velocity=np.array([0.1, -0.2, 0.3]),
    )  # fmt: skip
    ref = SimpleNamespace(
        position=np.zeros(3), velocity=np.zeros(3), acceleration=np.zeros(3),
        rotation=_random_rotation(3), angular_velocity=np.zeros(3),
    )  # fmt: skip
    d = np.array([1.0, 1.0, 0.0]) / np.sqrt(2.0)
    full, _, alpha_full = ctrl.object_wrench(0.0, est, ref)
    free, _, alpha = ctrl.object_wrench(0.0, est, ref, free_axis=d)
    assert abs(full[3:] @ d) > 1e-6 and abs(alpha_full @ d) > 1.0
    assert abs(free[3:] @ d) < 1e-15 and abs(alpha @ d) < 1e-12
    np.testing.assert_allclose(free[:3], full[:3])  # the force is untouched
    # across the axis the angular acceleration is the same
    np.testing.assert_allclose(alpha, alpha_full - (alpha_full @ d) * d, atol=1e-9)


def test_level4_cuboid_hinge_here_or_a_roll_first():
    """L4 goal 15 (its up direction 37 deg from the start's): a goal hinge where it lies,
    both fingers reaching it (one 'goal' primitive). L4 goal 7 (the goal's up direction
    below the horizon in the start's body frame: no hinge can hang it so from here): a roll
    first, onto a long face (its long axis stays horizontal, another face comes up) from
    which a goal hinge is feasible."""
    system, task, _ = _cuboid_system(4, 15)
    system._make_primitives()
    assert [p.kind for p in system.primitives] == ["goal"]
    plan = system._hinge_plan
    assert plan is not None and plan.unreachable == 0
    system, task, _ = _cuboid_system(4, 7)
    start = system.estimator.estimate.rotation
    assert system._hinge_options(start, task.start.position) == []
    system._make_primitives()
    assert [p.kind for p in system.primitives] == ["turn"] and system.primitives[0].place
    rolled = system.primitives[0].rotation
    assert abs(rolled[2, 1]) < 1e-9  # the long axis level
    assert abs(rolled[2, 2]) < 1e-9  # the face that was up is on a side now
    assert system._hinge_options(rolled, task.start.position)
    assert system._hinge_plan.unreachable == 0
    np.testing.assert_allclose(np.abs(system._hinge_plan.normals_local[:, 1]), 1.0)


def test_level4_cuboid_roll_primitive_reaches_its_orientation():
    """L4 goal 6: the first primitive rolls the cuboid about its long axis (hung from its
    end faces, it swings over as it comes off the table) and turns it about the vertical;
    put down and let go, it rests within 10 deg of that primitive's orientation (5.8)."""
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.episode import EpisodeConfig, run_episode

    task = goal_set(4, 7, half_sizes_m=CUBOID_HALF_M)[6]
    seen: dict = {}

    def watch(t, plant, system):
        if system.state == "place" and "planned" not in seen:
            seen["planned"] = system.primitives[0].rotation.copy()
            seen["kind"] = system.primitives[0].kind if system.primitives else None
        if "planned" in seen and system.state == "reset" and "error" not in seen:
            r = seen["planned"].T @ system.estimator.estimate.rotation
            seen["error"] = float(np.linalg.norm(pin.log3(r)))

    config = EpisodeConfig(object="cuboid", seconds=5.6, stop_when_held=False, record=False)
    run_episode(task, config, on_tick=watch)
    assert seen.get("kind") == "turn", seen
    assert seen["error"] < np.radians(10.0), np.degrees(seen["error"])


@pytest.mark.slow
def test_level4_cuboid_episode():
    """L4 goal 6, the full 15 s: a roll, then a goal hinge; last-step cost 0.0138 (4.9 deg,
    0.1 mm) in the run that set the bound 0.05."""
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.episode import EpisodeConfig, run_episode

    task = goal_set(4, 7, half_sizes_m=CUBOID_HALF_M)[6]
    config = EpisodeConfig(object="cuboid", seconds=15.0, stop_when_held=False, record=False)
    result = run_episode(task, config)
    assert result.cost < 0.05, (result.cost, result.events)


def test_level4_cuboid_passes_over_a_roll_that_rolls_a_contact_off():
    """L4 goal 22: the first roll regrasp turns the line through its end-face contacts in
    the hand far enough that a contact would roll more than ROLL_PAST_EDGE_M past its face's
    edge; the system takes the next roll, whose contacts stay on; with rolling_check off it
    takes the first. (The check was added for goal 13, which dropped on such a roll, 0.267,
    and gave 0.042 with the check; on the install of 2026-12-18 the same code no longer
    predicts goal 13's first roll to roll off, and goal 22 is the case.)"""
    from wbc.trifinger.hinge import ROLL_HEIGHT_M

    system, task, _ = _cuboid_system(4, 22)
    at = np.r_[task.start.position[:2], ROLL_HEIGHT_M]
    system.rolling_check = False
    system._make_primitives()
    assert [p.kind for p in system.primitives] == ["turn"]
    first_plan, first_end = system._hinge_plan, system.primitives[0].rotation
    system.rolling_check = True
    assert system._rolls_off(first_plan, 1, at, first_end)
    system._make_primitives()
    assert [p.kind for p in system.primitives] == ["turn"]
    plan, end = system._hinge_plan, system.primitives[0].rotation
    assert not system._rolls_off(plan, 1, at, end)
    assert float(np.linalg.norm(pin.log3(end @ first_end.T))) > 0.1  # another roll


def test_held_cuboid_does_not_swing_about_its_grasp_line():
    """Level 2 goal 3 holds the cuboid high at the fixed goal for ~9 s. The moment command
    about the line through the two grasping tips (which two point contacts cannot realise)
    is dropped on every tick; commanded, it set the cuboid swinging in the grasp (the error
    grew from 0.8 mm to 30 mm and the QP failed at 12.9 s, dropping it: cost 0.449)."""
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.episode import EpisodeConfig, make_scene, run_episode

    half = 0.5 * np.array(make_scene("cuboid").params["cuboid_size_m"])
    task = goal_set(2, 4, half_sizes_m=half)[3]
    about_line: list[float] = []
    errors: list[tuple[float, float]] = []

    def watch(t, plant, system):
        if system.state != "goal":
            return
        est = system.estimator.estimate  # the contact places the controller was given
        tips = est.position + system._tips_local @ est.rotation.T
        d = (tips[1] - tips[0]) / np.linalg.norm(tips[1] - tips[0])
        about_line.append(abs(float(system.ctrl.wrench_command[3:] @ d)))
        position, _ = plant.object_pose("object")
        errors.append((t, float(np.linalg.norm(position - task.goal.position))))

    config = EpisodeConfig(object="cuboid", seconds=13.5, stop_when_held=False, record=False)
    result = run_episode(task, config, on_tick=watch)
    assert len(about_line) > 5000, "the cuboid was not held for 5 s"
    assert max(about_line) < 1e-12  # [N·m]; the moments commanded are ~1e-3
    late = [e for t, e in errors if t > 8.0]
    assert late and max(late) < 3e-3, max(late)
    assert result.fallbacks == 0
    assert all(h.src != "goal" for h in result.history[1:] if h.t > 5.0)


def test_cuboid_gains_by_level():
    from wbc.errors import InvalidInput
    from wbc.trifinger.controller import Gains

    for level in (1, 2, 3):
        assert Gains.cuboid(level).object_speed_mps == pytest.approx(0.10)
    assert Gains.cuboid(4).object_speed_mps == pytest.approx(Gains().object_speed_mps)
    assert Gains.cuboid(4).object_speed_mps == pytest.approx(0.15)
    # the free fingertip motions: faster at level 4 only (its episodes are short of time)
    assert Gains.cuboid(4).tip_speed_mps == pytest.approx(0.6)
    for level in (1, 2, 3):
        assert Gains.cuboid(level).tip_speed_mps == pytest.approx(Gains().tip_speed_mps)
    for level in (1, 4):  # the rest of the cuboid's defaults at every level
        g = Gains.cuboid(level)
        assert (g.squeeze_force_N, g.object_integral_limit_ms) == (0.8, 0.1)
    with pytest.raises(InvalidInput, match="level must be 1, 2, 3 or 4, got 5"):
        Gains.cuboid(5)


def _level1_goal4(gains=None):
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.episode import EpisodeConfig, run_episode

    task = goal_set(1, 5, half_sizes_m=CUBOID_HALF_M)[4]
    config = EpisodeConfig(object="cuboid", gains=gains, seconds=15.0, record=False)
    return run_episode(task, config)


def test_cuboid_long_carry_is_set_down_at_the_goal():
    """L1 goal 4: a 20 cm carry to near the arena edge. At the levels 1-3 carry speed (0.10
    m/s) the cuboid is held at the goal within the level's target cost (0.0011 at 15 s in the
    20-goal table); at 0.15 m/s it swung in the grasp and was lost (0.118) when the speed was
    chosen. (A slow test said so until session 31, when it had gone stale: 0.00085 at 0.15
    m/s with the code since.)"""
    result = _level1_goal4()
    assert result.cost <= 0.005, (result.cost, result.events)
    assert result.success


def test_level4_cuboid_goal_hinge_keeps_the_lower_links_off_it_at_the_goal():
    """L4 goal 7, set down after its roll: the goal hinge that only checks the cuboid at the
    goal in its orientation now takes fingers 1 and 2, and at the goal pose finger 1's lower
    link runs into the cuboid (in the episode it lay on it and held it 40 deg off). With
    goal_link_check (the default) the hinge's fingers clear it there by LINK_RADIUS_M."""
    from wbc.trifinger.reach import LINK_RADIUS_M

    system, task, half = _cuboid_system(4, 7)
    system._make_primitives()
    assert [p.kind for p in system.primitives] == ["turn"]
    rolled = system.primitives[0].rotation
    resting = np.r_[task.start.position[:2], float(np.abs(rolled[2]) @ half)]
    xyzw = pin.Quaternion(rolled).coeffs()
    camera = (resting, np.r_[xyzw[3], xyzw[:3]], 0.0)

    def goal_clearance(check: bool):
        s, _, _ = _cuboid_system(4, 7)
        assert s.goal_link_check  # the default
        s.goal_link_check = check
        s.shaft_check = False  # the link check alone (the shaft check also rejects (1, 2))
        s.estimator.reset()
        s.estimator.update(0.0, camera, s.home_tips, np.zeros((3, 3)))
        s._reach_now = s._reach_fn()
        s._make_primitives()
        assert [p.kind for p in s.primitives] == ["goal"]
        plan = s._hinge_plan
        fingers = list(plan.fingers)
        targets = s.home_tips.copy()
        targets[fingers] = task.goal.position + plan.tips_local @ s.goal_rotation.T
        q, residual = s._finger_reach.solve(s._q, targets)
        assert np.all(residual[fingers] < 1e-3)
        reach = s._finger_reach
        return plan.fingers, [
            reach.link_clearance(q, i, task.goal.position, s.goal_rotation, half) for i in fingers
        ]

    fingers, clearance = goal_clearance(False)
    assert fingers == (1, 2) and clearance[0] < LINK_RADIUS_M, clearance
    fingers, clearance = goal_clearance(True)
    assert min(clearance) >= LINK_RADIUS_M, (fingers, clearance)


def test_level4_cuboid_far_goal_is_rolled_on_the_way_over_it():
    """L4 goal 11 (the goal 21 cm away, a roll first): with roll_carry (the default) the roll
    is set down at the goal's x, y, at ROLL_HEIGHT_M while it rolls, and both fingers reach
    their contacts there in the rolled orientation; without it the roll is where it lies
    (NaN x, y). Goal 7 (6 cm away) rolls where it lies either way."""
    from wbc.trifinger.hinge import ROLL_HEIGHT_M

    system, task, half = _cuboid_system(4, 11)
    assert system.roll_carry
    system._make_primitives()
    (prim,) = system.primitives
    assert prim.kind == "turn" and prim.place
    np.testing.assert_allclose(prim.position, np.r_[task.goal.position[:2], ROLL_HEIGHT_M])
    plan = system._hinge_plan
    fingers = list(plan.fingers)
    targets = system.home_tips.copy()
    targets[fingers] = prim.position + plan.tips_local @ prim.rotation.T
    np.testing.assert_array_less(_reached_by_ik(system, fingers, targets[fingers]), 0.004)
    system, _, _ = _cuboid_system(4, 11)
    system.roll_carry = False
    system._make_primitives()
    assert np.all(np.isnan(system.primitives[0].position[:2]))
    system, _, _ = _cuboid_system(4, 7)
    system._make_primitives()
    assert system.primitives[0].kind == "turn"
    assert np.all(np.isnan(system.primitives[0].position[:2]))


def test_torque_margin_weights_grow_from_the_share_to_the_limit():
    """The torque-margin cost's weights: 0 below ``torque_margin_share`` of a joint's effort
    limit, ``torque_margin_weight`` · s² between (s from 0 at the share to 1 at the limit),
    ``torque_margin_weight`` at and past the limit; zeros before the first tick."""
    from wbc.trifinger.controller import TriFingerController
    from wbc.trifinger.episode import make_scene

    ctrl = TriFingerController(make_scene("cuboid"))
    assert not ctrl.torque_margin  # off by default (an ablation)
    limit = ctrl.robot.effort_limit
    g = ctrl.gains
    ratio = np.array([0.0, 0.5, 0.7, 0.85, 1.0, 1.2, -0.85, -1.0, 0.775])
    expected = g.torque_margin_weight * np.array([0, 0, 0, 0.25, 1, 1, 0.25, 1, 0.0625])
    np.testing.assert_allclose(ctrl.torque_margin_weights(ratio * limit), expected, atol=1e-12)
    np.testing.assert_array_equal(ctrl.torque_margin_weights(None), np.zeros(9))


def test_torque_margin_cost_lowers_the_torques_of_a_held_cuboid():
    """In the cuboid's grasp QP (level-1 goal 0, held in Goal), the torque-margin task is on
    and each tick's weights come from the torques of the tick before; solved with every
    joint's last torque at its limit and a large weight, the torques come out smaller."""
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.episode import EpisodeConfig, make_scene, run_episode

    scene = make_scene("cuboid")
    task = goal_set(1, 1, half_sizes_m=0.5 * np.array(scene.params["cuboid_size_m"]))[0]
    seen = {}

    def turn_on(t, plant, system):
        system.ctrl.torque_margin = True  # from the first tick (long before the grasp)
        probe(t, plant, system)

    def probe(t, plant, system):
        ctrl = system.ctrl
        before = seen.pop("tau", None)
        seen["tau"] = system.result.tau.copy()
        if "free" in seen or system.state != "goal" or t < 2.0:
            return
        assert ctrl.torque_task is not None
        np.testing.assert_array_equal(ctrl.torque_task.weight, ctrl.torque_margin_weights(before))
        state = plant.read()
        seen["free"] = ctrl.solve(state.q, state.v, t).tau
        ctrl.gains = ctrl.gains.replace(torque_margin_weight=1e3)
        ctrl._last_tau = ctrl.robot.effort_limit.copy()
        seen["loaded"] = ctrl.solve(state.q, state.v, t).tau
        np.testing.assert_allclose(ctrl.torque_task.weight, np.full(9, 1e3))

    run_episode(task, EpisodeConfig(object="cuboid", seconds=2.05, record=False), on_tick=turn_on)
    assert "free" in seen, "the grasp did not close by 2.0 s"
    assert np.linalg.norm(seen["loaded"]) < 0.9 * np.linalg.norm(seen["free"]), seen


def test_torque_margin_share_outside_0_1_is_refused_before_anything_changes():
    from wbc.errors import InvalidInput
    from wbc.trifinger.controller import TriFingerController
    from wbc.trifinger.episode import make_scene

    ctrl = TriFingerController(make_scene("cuboid"))
    ctrl.torque_margin = True
    normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    ctrl.grasp((0, 1), normals)
    for bad in (1.0, -0.1):
        ctrl.gains = ctrl.gains.replace(torque_margin_share=bad)
        with pytest.raises(InvalidInput, match=r"torque_margin_share must be in \[0, 1\)"):
            ctrl.grasp((1, 2), normals)
        assert ctrl.fingers == (0, 1) and ctrl.torque_task is not None


def test_estimator_camera_fresh_is_the_age_of_the_last_sample():
    """``camera_fresh``: the last camera sample at most ``roll_max_age_s`` (20 ms) old at the
    last update; the noisy camera's samples are 90 ms late, so its swing is never damped."""
    est = ObjectEstimator(roll_max_age_s=0.02)
    tips, vel = np.zeros((3, 3)), np.zeros((3, 3))
    pose = (np.array([0.0, 0.0, 0.01]), np.array([1.0, 0.0, 0.0, 0.0]))
    assert not est.camera_fresh  # no sample yet
    est.update(1.0, (*pose, 1.0), tips, vel)
    assert est.camera_fresh
    est.update(1.015, (*pose, 1.0), tips, vel)
    assert est.camera_fresh
    est.update(1.025, (*pose, 1.0), tips, vel)
    assert not est.camera_fresh
    est.update(1.1, (*pose, 1.01), tips, vel)  # a new sample, 90 ms late
    assert not est.camera_fresh


def test_no_progress_timer_fires_only_after_a_window_without_progress():
    """The stuck check's timer: a distance above the floor that has not come nearer by the
    progress step for the window fires; each such step, or reaching the floor, starts over."""
    from wbc.trifinger.fsm import _NoProgress

    timer = _NoProgress(floor_m=0.005, progress_m=0.001, seconds=1.0)
    assert not timer(0.0, 0.020)
    assert not timer(0.9, 0.0195)  # 0.5 mm nearer: not progress, the window runs on
    assert timer(1.0, 0.0195)
    timer.reset()
    assert not timer(2.0, 0.020)
    assert not timer(2.8, 0.0185)  # 1.5 mm nearer: the window starts again at 2.8 s
    assert not timer(3.7, 0.0185)
    assert timer(3.8, 0.0185)
    assert not timer(4.0, 0.004)  # at the floor: off
    assert not timer(4.5, 0.020)  # a new window from 4.5 s
    assert timer(5.5, 0.020)


def test_cuboid_placement_takes_fingers_that_can_press_into_their_faces():
    """L3 goal 139 (the cuboid 10 cm from the centre, goal 17 cm away): without the press
    check the placement has a finger that reaches its contact but not 5 mm into the face (a
    joint at its limit); in the episode Into timed out four times on that grasp (0.45). With
    it (:attr:`TriFingerSystem.press_check`, on for the cuboid at levels 1-3) every finger
    of the placement reaches its contact pressed in, and the placement is not the same."""
    from wbc.trifinger import fsm as fsm_module
    from wbc.trifinger.grasp import _REACH_TOL_M

    system, task, _ = _cuboid_system(3, 139)
    assert system.press_check
    # that finger's joint was at its limit: the limit check (on by default at the goal)
    # could reject that placement too; off here, the press check alone is tested
    system.limit_check = False
    system._reach_now = system._reach_fn()
    start = task.start.position
    rotation = system.estimator.estimate.rotation

    def pressed_residuals(plan):
        tips = plan.tips_world(start, rotation)
        tips = tips - fsm_module._PRESS_CHECK_M * plan.normals_world(rotation)
        return np.array(
            [system._reach_now(f, tips[k][None])[0] for k, f in enumerate(plan.fingers)]
        )

    plans = []
    for check in (False, True):
        system.press_check = check
        system._enter_align()  # the placement of the first Align, from the home posture
        plans.append(system.plan)
    unchecked, checked = plans
    assert unchecked.unreachable == 0 and pressed_residuals(unchecked).max() > _REACH_TOL_M
    assert checked.unreachable == 0 and pressed_residuals(checked).max() <= _REACH_TOL_M
    assert checked.fingers != unchecked.fingers or not np.allclose(
        checked.points_local, unchecked.points_local
    )


def test_plan_grasp_rejects_a_bad_press_depth():
    with pytest.raises(InvalidInput, match="press_m"):
        plan_grasp(CUBOID_HALF_M, np.array([0.0, 0.0, 0.01]), np.eye(3), press_m=-0.001)
    with pytest.raises(InvalidInput, match="press_m"):
        plan_grasp(CUBOID_HALF_M, np.array([0.0, 0.0, 0.01]), np.eye(3), press_m=float("nan"))


def test_cuboid_placement_keeps_the_joints_off_their_limits_at_the_goal():
    """L3 goal 234: without the limit check the placement (fingers 0 and 2) holds the cuboid
    at the goal with finger 0's middle joint at its lower limit (the IK clips it there and
    still reaches the contact); in the episode the QP could not realise the swing damping
    across the hinge line and the hold oscillated until it failed (0.177). With
    :attr:`TriFingerSystem.limit_check` every joint of the placement's posture at the goal
    keeps _LIMIT_MARGIN_RAD from its limits."""
    from wbc.trifinger import fsm as fsm_module

    system, task, _ = _cuboid_system(3, 234)
    assert system.limit_check  # on for the cuboid at levels 1-3
    rotation = system.estimator.estimate.rotation
    reach = system._finger_reach

    def least_room(plan) -> float:
        """The least room [rad] of a joint of the plan's fingers at the goal."""
        tips = system.home_tips.copy()
        tips[list(plan.fingers)] = plan.tips_world(task.goal.position, rotation)
        q, residual = reach.solve(system._q, tips)
        assert np.all(residual[list(plan.fingers)] < 0.004)  # reached
        j = np.concatenate([np.arange(3 * f, 3 * f + 3) for f in plan.fingers])
        return float(np.min(np.minimum(q[j] - reach.lower[j], reach.upper[j] - q[j])))

    plans = []
    for check in (False, True):
        system.limit_check = check
        system._reach_now = system._reach_fn()
        system._enter_align()  # the placement of the first Align, from the home posture
        plans.append(system.plan)
    unchecked, checked = plans
    assert unchecked.fingers == (0, 2) and least_room(unchecked) < 1e-6
    assert checked.unreachable == 0 and checked.fingers != unchecked.fingers
    assert least_room(checked) >= fsm_module._LIMIT_MARGIN_RAD


def test_level4_goal_hinge_contacts_are_moved_against_their_predicted_rolling():
    """``TriFingerSystem.roll_compensation`` (on by default since the fresh L4 goals 300-459:
    0.1525 -> 0.1398 over 160 goals): fresh L4 goal 369's first grasp is a goal hinge whose
    tips the rolling prediction moves by several mm on the way to the goal; with the
    compensation its contacts are the planned ones moved against that prediction
    (:func:`compensated_contacts`), without it they are the planned ones."""
    from wbc.trifinger.hinge import compensated_contacts

    plans = {}
    for on in (True, False):
        system, _, _ = _cuboid_system(4, 369)
        assert system.roll_compensation
        system.roll_compensation = on
        system._enter_align()
        assert system.plan is system._hinge_plan
        assert [p.kind for p in system.primitives] == ["goal"]
        plans[on] = system.plan
    off = plans[False]
    axis = int(np.argmax(np.abs(off.normals_local[0])))
    shifts = system._rolling(off, axis, system.goal.position, system.goal_rotation)
    assert np.max(np.abs(shifts)) > 0.003  # several mm of predicted rolling
    points, tips = compensated_contacts(
        system.ctrl.object_half_sizes,
        axis,
        off.points_local,
        off.normals_local,
        shifts,
        system.ctrl.tip_radius,
    )
    np.testing.assert_allclose(plans[True].points_local, points, atol=1e-12)
    np.testing.assert_allclose(plans[True].tips_local, tips, atol=1e-12)
    assert np.max(np.abs(plans[True].points_local - off.points_local)) > 0.002


def test_level4_goal_hinge_compensation_is_scaled_down_to_keep_the_tips_off_the_table():
    """Fresh L4 goal 226: moved against all of its predicted rolling, the goal hinge's tips
    would be 6 mm above the table (the bound is 14 mm); the plan takes the largest share of
    the compensation (of 1, 0.75, 0.5, 0.25) whose tips stay above the bound, not none."""
    from wbc.trifinger.hinge import compensated_contacts

    plans = {}
    for on in (True, False):
        system, _, _ = _cuboid_system(4, 226)
        system.roll_compensation = on
        system._enter_align()
        assert system.plan is system._hinge_plan
        plans[on] = system.plan
    off, est = plans[False], system.estimator.estimate
    axis = int(np.argmax(np.abs(off.normals_local[0])))
    shifts = system._rolling(off, axis, system.goal.position, system.goal_rotation)

    def lowest(tips):
        return float(np.min((est.position + tips @ est.rotation.T)[:, 2]))

    args = (system.ctrl.object_half_sizes, axis, off.points_local, off.normals_local)
    full = compensated_contacts(*args, shifts, system.ctrl.tip_radius)[1]
    assert lowest(full) < 0.014 <= lowest(off.tips_local)
    shares = [
        s
        for s in (0.75, 0.5, 0.25)
        if lowest(compensated_contacts(*args, s * shifts, system.ctrl.tip_radius)[1]) >= 0.014
    ]
    assert shares
    points, tips = compensated_contacts(*args, shares[0] * shifts, system.ctrl.tip_radius)
    np.testing.assert_allclose(plans[True].points_local, points, atol=1e-12)
    assert lowest(plans[True].tips_local) >= 0.014


def test_level4_cuboid_roll_ending_late_is_held_at_the_goal():
    """L4 goal 737 (fresh when it was run): its second roll, carried over the goal, is put
    down at 7.13 s. Told the episode ends at 10 s (the endgame from 5.5 s), the controller
    does not finish it and put it down: from 5.5 s the grasp carries the cuboid to the goal
    position and holds it there; told nothing (planned_seconds None), it puts it down."""
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.episode import EpisodeConfig, run_episode

    task = goal_set(4, 738, half_sizes_m=CUBOID_HALF_M)[737]
    runs = {}
    for planned in (10.0, None):
        seen: dict = {"states": set()}

        def watch(t, plant, system, seen=seen):
            seen["states"].add(system.state)
            seen["kind"] = system.primitives[0].kind if system.primitives else None

        config = EpisodeConfig(
            object="cuboid", seconds=8.0, planned_seconds=planned, stop_when_held=False
        )
        runs[planned] = (run_episode(task, config, on_tick=watch), seen)
    held, seen = runs[10.0]
    assert any("held to the end" in e for e in held.events), held.events
    assert "place" not in seen["states"] and seen["kind"] == "hold"
    assert held.position_error_m < 0.01, held.position_error_m
    placed, seen = runs[None]
    assert "place" in seen["states"] and not any("held" in e for e in placed.events)
    assert placed.position_error_m > 0.03, placed.position_error_m  # set down on the table


def test_level4_cuboid_roll_hung_short_is_tipped_onto_its_face():
    """L4 goal 312 (a screening goal when it was run): its first roll comes off the table
    hung 49 deg short of its set-down orientation about its long axis (a fingertip slid on
    an end face). Let go there, it falls back onto the face it lay on; with the roll tip it
    is turned about its lowest long edge on the table first and lands on the face it should
    come to."""
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.episode import EpisodeConfig, run_episode

    task = goal_set(4, 313, half_sizes_m=CUBOID_HALF_M)[312]
    landed = {}
    for tip in (True, False):
        seen: dict = {}

        def watch(t, plant, system, seen=seen, tip=tip):
            system.roll_tip = tip
            prim = system.primitives[0] if system.primitives else None
            if system.state == "place" and prim is not None and prim.kind == "turn":
                seen.setdefault("set_down", prim.rotation.copy())
            elif system.state == "align" and "set_down" in seen and "off_rad" not in seen:
                _, quat = plant.object_pose("object")
                rotation = pin.Quaternion(*quat).toRotationMatrix()
                seen["off_rad"] = np.linalg.norm(pin.log3(seen["set_down"] @ rotation.T))

        config = EpisodeConfig(object="cuboid", seconds=8.5, stop_when_held=False)
        result = run_episode(task, config, on_tick=watch)
        landed[tip] = (seen["off_rad"], result.events)
    off, events = landed[True]
    assert any("roll tipped" in e for e in events), events
    assert off < np.radians(10.0), np.degrees(off)
    off, events = landed[False]
    assert not any("roll tipped" in e for e in events), events
    assert off > np.radians(80.0), np.degrees(off)  # back on the face it lay on


def test_planned_seconds_must_be_positive_or_none():
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.episode import EpisodeConfig, run_episode

    task = goal_set(4, 1, half_sizes_m=CUBOID_HALF_M)[0]
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(InvalidInput, match="planned_seconds must be > 0 or None, got"):
            run_episode(task, EpisodeConfig(object="cuboid", seconds=0.01, planned_seconds=bad))
