"""The cuboid's level-4 geometry (wbc/trifinger/hinge.py): the error about the hinge line, the
nudge's push points and legs, the roll regrasps. Pure geometry: no plant, no QP."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.errors import InvalidInput
from wbc.trifinger.benchmark import goal_set
from wbc.trifinger.grasp import face_normals_local
from wbc.trifinger.hinge import (
    COMPENSATE_SHARE,
    HINGE_OFFSET_SHARE,
    NUDGE_CLEARANCE_M,
    NUDGE_PRESS_M,
    NUDGE_WORSE_RAD,
    Nudge,
    compensated_contacts,
    hinge_error,
    hinge_options,
    nudge_candidates,
    roll_options,
    rolling_shifts,
    stays_on_faces,
    swung_rotation,
)
from wbc.trifinger.primitives import level_rotation

HALF_M = np.array([0.01, 0.04, 0.01])  # the cuboid: long axis = body y
TIP_RADIUS_M = 0.0095


def _hung(rng):
    """A cuboid hung from the line through its ±x faces (contacts 7 mm above the centre),
    at a random orientation about that line and a random yaw."""
    yaw = pin.exp3(np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)]))
    swing = pin.exp3(np.array([rng.uniform(-0.6, 0.6), 0.0, 0.0]))
    rotation = yaw @ swing
    position = np.array([0.02, -0.03, 0.07])
    tips_local = np.array(
        [[HALF_M[0] + TIP_RADIUS_M, 0, 0.007], [-HALF_M[0] - TIP_RADIUS_M, 0, 0.007]]
    )
    tips = position + tips_local @ rotation.T
    normals_local = np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    return rotation, position, tips, normals_local


@pytest.mark.parametrize("seed", range(4))
def test_hinge_error_is_the_angle_about_the_line(seed):
    rng = np.random.default_rng(seed)
    rotation, _, tips, _ = _hung(rng)
    d = (tips[1] - tips[0]) / np.linalg.norm(tips[1] - tips[0])
    angle = rng.uniform(-1.0, 1.0)
    goal = pin.exp3(d * angle) @ rotation  # turned about the line only
    err, direction, mid = hinge_error(tips, rotation, goal)
    assert err == pytest.approx(angle, abs=1e-12)
    np.testing.assert_allclose(direction, d, atol=1e-12)
    np.testing.assert_allclose(mid, tips.mean(axis=0), atol=1e-15)
    # a turn about an axis across the line has no component about it
    across = np.cross(d, [0.0, 0.0, 1.0])
    across /= np.linalg.norm(across)
    err, _, _ = hinge_error(tips, rotation, pin.exp3(across * angle) @ rotation)
    assert abs(err) < 1e-12


@pytest.mark.parametrize("seed", range(4))
def test_nudge_candidates_turn_it_the_right_way(seed):
    """Every push point's inward push has a moment about the hinge line of the error's sign;
    none is on a hinge face or on a face turned down; the largest moment comes first; the
    other sign of the error gets the other points."""
    rng = np.random.default_rng(seed)
    rotation, position, tips, normals_local = _hung(rng)
    _, d, mid = hinge_error(tips, rotation, rotation)
    err = 0.3

    def moments(candidates):
        out = []
        for tip, n in candidates:
            assert abs(n[0]) < 1e-12  # not a ±x (hinge) face
            assert (rotation @ n)[2] >= -0.3  # not under the object
            point = tip - TIP_RADIUS_M * n  # on the face
            assert np.all(np.abs(point) <= HALF_M + 1e-12)
            assert float(np.max(np.abs(point) / HALF_M)) == pytest.approx(1.0)
            force = -(rotation @ n)
            out.append(float(d @ np.cross(position + rotation @ point - mid, force)))
        return np.array(out)

    args = (HALF_M, TIP_RADIUS_M, position, rotation, normals_local)
    plus = moments(nudge_candidates(*args, err, d, mid))
    minus = moments(nudge_candidates(*args, -err, d, mid))
    assert plus.size and minus.size
    assert np.all(plus * np.sign(err) > 0) and np.all(minus * np.sign(err) < 0)
    assert np.all(np.diff(np.abs(plus)) <= 1e-15)  # largest moment first
    # all face points that push one way or the other (those off the line's plane)
    faces = [n for n in face_normals_local() if abs(n[0]) < 0.5 and (rotation @ n)[2] >= -0.3]
    assert plus.size + minus.size <= 9 * len(faces)


def test_nudge_legs_end_on_the_arc_about_the_line():
    rng = np.random.default_rng(7)
    rotation, position, tips, normals_local = _hung(rng)
    goal = pin.exp3(np.array([0.0, 0.0, 0.4])) @ rotation
    hinge = hinge_error(tips, rotation, goal)
    err, d, mid = hinge
    tip, n = nudge_candidates(HALF_M, TIP_RADIUS_M, position, rotation, normals_local, *hinge)[0]
    nudge = Nudge.plan(tip, n, position, rotation, HALF_M, hinge, 0.1, 0.4, 0.03)
    (above, _), (pre, _), (at, _), (turned, speed) = nudge.legs
    tip_w, n_w = position + rotation @ tip, rotation @ n
    np.testing.assert_allclose(at, tip_w)
    np.testing.assert_allclose(pre, tip_w + NUDGE_CLEARANCE_M * n_w)
    top = position[2] + np.abs(rotation[2]) @ HALF_M
    np.testing.assert_allclose(above[:2], pre[:2])
    assert above[2] >= top + 0.03 - 1e-12
    # the last leg: the pressed face point turned about the line by the error
    pressed = tip_w - NUDGE_PRESS_M * n_w - mid
    end = turned - mid
    np.testing.assert_allclose(end @ d, pressed @ d, atol=1e-12)  # along the line: unchanged
    a, b = pressed - (pressed @ d) * d, end - (end @ d) * d
    assert np.linalg.norm(a) == pytest.approx(np.linalg.norm(b), rel=1e-12)
    angle = np.arctan2(d @ np.cross(a, b), a @ b)
    assert angle == pytest.approx(err, abs=1e-12)
    assert speed == 0.02


def _planned_nudge(seed):
    """A hung cuboid 0.4 rad off about its line and the nudge at its best push point:
    (rotation, position, tip (object frame), face normal, Nudge)."""
    rotation, position, tips, normals_local = _hung(np.random.default_rng(seed))
    hinge = hinge_error(tips, rotation, pin.exp3(np.array([0.0, 0.0, 0.4])) @ rotation)
    tip, n = nudge_candidates(HALF_M, TIP_RADIUS_M, position, rotation, normals_local, *hinge)[0]
    nudge = Nudge.plan(tip, n, position, rotation, HALF_M, hinge, 0.1, 0.4, 0.03)
    return rotation, position, tip, n, nudge


def _run(nudge, tip, rotation, errors, t_end, dt=0.001):
    """Track the nudge's target exactly; ``errors(t)`` is the goal error [rad]."""
    path, t = [tip.copy()], 0.0
    while t < t_end:
        target = nudge.update(t, tip, rotation, errors(t))
        if target is None:
            return np.array(path), t
        tip = target[0].copy()
        path.append(tip)
        t += dt
    return np.array(path), None


def test_nudge_visits_its_legs_in_order_and_stays_as_a_stop():
    rotation, position, tip, n, nudge = _planned_nudge(3)
    start = np.array([0.0, 0.1, 0.2])
    path, ended = _run(nudge, start, rotation, lambda t: 0.4 - 0.01 * t, 6.0)
    assert ended is None  # the error fell: it never backs off
    assert not nudge.retracting
    hit = [int(np.argmin(np.linalg.norm(path - p, axis=1))) for p, _ in nudge.legs]
    for (p, _), k in zip(nudge.legs, hit, strict=True):
        assert np.linalg.norm(path[k] - p) < 1e-9
    assert hit == sorted(hit)  # in order
    # and it stays at the last point (a stop) to the end
    assert np.max(np.linalg.norm(path[hit[-1] :] - nudge.legs[-1][0], axis=1)) < 1e-9
    assert len(path) - hit[-1] > 1500


def test_nudge_backs_off_when_the_error_grows():
    rotation, position, tip, n, nudge = _planned_nudge(5)
    t_worse = 1.0

    def errors(t):  # falls to 0.3, then grows past best + NUDGE_WORSE_RAD at t_worse
        return 0.3 if t < t_worse else 0.3 + 1.5 * NUDGE_WORSE_RAD

    path, ended = _run(nudge, position + rotation @ tip, rotation, errors, 5.0)
    assert nudge.retracting and ended is not None and ended > t_worse
    k = int(round(t_worse / 0.001))
    at = path[k]  # the tip when it gave up
    np.testing.assert_allclose(path[-1], at + NUDGE_CLEARANCE_M * (rotation @ n), atol=1e-12)
    assert nudge.best_rad == pytest.approx(0.3)


def test_roll_options_set_it_down_face_up_with_a_goal_hinge():
    """L4 goal 7 (its up direction below the horizon in the start's body frame): no hinge
    where it lies; each roll option rests on a face (level), its long axis level, is hung
    from the end faces, and has a goal hinge; a cuboid standing on an end face has none."""
    task = goal_set(4, 8, half_sizes_m=HALF_M)[7]
    start = _rotation(task.start.quaternion)
    position = np.asarray(task.start.position, dtype=float)
    goal = _rotation(task.goal.quaternion)
    assert hinge_options(HALF_M, TIP_RADIUS_M, start, position, goal) == []
    options = roll_options(HALF_M, TIP_RADIUS_M, start, position, goal)
    assert options
    scores = [o[0] for o in options]
    assert scores == sorted(scores)
    for _, offset, end in options:
        np.testing.assert_allclose(level_rotation(end), end, atol=1e-9)
        assert abs(end[2, 1]) < 1e-9  # the long axis level
        assert abs(offset[1]) < 1e-12  # in the end faces' plane (the contacts on them)
        assert hinge_options(HALF_M, TIP_RADIUS_M, end, position, goal)
    standing = pin.exp3(np.array([np.pi / 2, 0.0, 0.0])) @ start  # long axis vertical
    assert roll_options(HALF_M, TIP_RADIUS_M, standing, position, goal) == []


@pytest.mark.parametrize("goal_index", range(12))
def test_hinge_and_roll_offsets_stay_within_their_share_of_the_faces(goal_index):
    """Every goal hinge and roll regrasp of an L4 goal puts its contacts at most
    HINGE_OFFSET_SHARE of the face's half sizes off the face centre, and along one of the
    face's two directions at that bound (the offset is as long as the share allows)."""
    task = goal_set(4, 12, half_sizes_m=HALF_M)[goal_index]
    start = _rotation(task.start.quaternion)
    position = np.asarray(task.start.position, dtype=float)
    goal = _rotation(task.goal.quaternion)
    offsets = [
        (axis, o) for _, axis, o in hinge_options(HALF_M, TIP_RADIUS_M, start, position, goal)
    ]
    long = int(np.argmax(HALF_M))
    offsets += [(long, o) for _, o, _ in roll_options(HALF_M, TIP_RADIUS_M, start, position, goal)]
    if not offsets:
        pytest.skip("no hinge and no roll here")
    for axis, offset in offsets:
        others = [i for i in range(3) if i != axis]
        used = np.abs(offset[others]) / HALF_M[others]
        assert offset[axis] == 0.0
        assert np.all(used <= HINGE_OFFSET_SHARE + 1e-12), (axis, offset)
        assert np.max(used) > HINGE_OFFSET_SHARE - 1e-12, (axis, offset)


def _rotation(q):
    return pin.Quaternion(q[0], q[1], q[2], q[3]).normalized().toRotationMatrix()


def test_two_rolls_when_the_goal_needs_the_bottom_face_up():
    """L4 goal 10 (its up direction is the start's bottom face, 0.85): no single roll leads
    to a goal hinge; with two allowed, the first is a 90-deg roll about the long axis, after
    which one more does."""
    task = goal_set(4, 11, half_sizes_m=HALF_M)[10]
    start = _rotation(task.start.quaternion)
    position = np.asarray(task.start.position, dtype=float)
    goal = _rotation(task.goal.quaternion)
    assert roll_options(HALF_M, TIP_RADIUS_M, start, position, goal) == []
    options = roll_options(HALF_M, TIP_RADIUS_M, start, position, goal, rolls=2)
    assert options
    assert start[2, 2] > 0.999  # it starts on its -z face
    for _, _, end in options:
        assert abs(end[2, 1]) < 1e-9  # the long axis level
        assert abs(end[2, 2]) < 1e-9  # the top face on a side
        assert hinge_options(HALF_M, TIP_RADIUS_M, end, position, goal) == []
        assert roll_options(HALF_M, TIP_RADIUS_M, end, position, goal)


@pytest.mark.parametrize("seed", range(4))
def test_swung_rotation_keeps_the_line_and_leaves_a_turn_across_it(seed):
    """The swung orientation differs from the start by a turn about the line only and from
    the end by a turn across the line only."""
    rng = np.random.default_rng(seed)
    r0 = pin.exp3(rng.uniform(-np.pi, np.pi, 3) / 2)
    r1 = pin.exp3(rng.uniform(-np.pi, np.pi, 3) / 2)
    for axis in range(3):
        swung = swung_rotation(axis, r0, r1)
        np.testing.assert_allclose(swung[:, axis], r0[:, axis], atol=1e-12)
        about_line = pin.log3(swung @ r0.T)
        assert np.linalg.norm(np.cross(about_line, r0[:, axis])) < 1e-9
        across = pin.log3(r1 @ swung.T)
        assert abs(float(across @ r0[:, axis])) < 1e-9
        assert np.linalg.norm(across) == pytest.approx(
            np.arccos(np.clip(r0[:, axis] @ r1[:, axis], -1.0, 1.0)), abs=1e-9
        )
    np.testing.assert_allclose(swung_rotation(1, r0, r0), r0, atol=1e-15)
    with pytest.raises(InvalidInput, match="axis must be 0, 1 or 2"):
        swung_rotation(3, r0, r1)


def test_rolling_shifts_of_tips_fixed_in_the_world_and_turning_with_the_object():
    """A tip that keeps its orientation while the object turns by 0.5 rad about an axis in
    the face plane rolls r * 0.5 across that axis (-r θ × n); about the face normal it only
    spins; a tip turning with the object rolls nothing."""
    r = 0.01
    normals = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])  # the end faces
    still = np.stack([np.eye(3)] * 2)
    r0 = np.eye(3)
    yaw = pin.exp3(np.array([0.0, 0.0, 0.5]))
    shifts = rolling_shifts(r, normals, r0, yaw, still, still)
    np.testing.assert_allclose(shifts[0], [0.005, 0.0, 0.0], atol=1e-12)  # -r (0.5 z) × y
    np.testing.assert_allclose(shifts[1], -shifts[0], atol=1e-12)  # the opposite face
    spin = pin.exp3(np.array([0.0, 0.3, 0.0]))
    np.testing.assert_allclose(rolling_shifts(r, normals, r0, spin, still, still), 0, atol=1e-15)
    turning = np.stack([yaw] * 2)
    np.testing.assert_allclose(rolling_shifts(r, normals, r0, yaw, still, turning), 0, atol=1e-15)


def test_stays_on_faces_up_to_past_edge_m():
    """End faces (x, z within 10 mm): a contact at 7 mm rolled by 6 mm is 3 mm past the edge:
    on the face with a 4 mm allowance, off with 2 mm; the opposite contact rolls back."""
    points = np.array([[0.007, -0.04, 0.0], [0.007, 0.04, 0.0]])
    shift = np.array([0.006, 0.0, 0.0])
    shifts = np.array([shift, -shift])
    assert stays_on_faces(HALF_M, 1, points, shifts, 0.004)
    assert not stays_on_faces(HALF_M, 1, points, shifts, 0.002)
    assert stays_on_faces(HALF_M, 1, points, np.zeros((2, 3)), 0.0)
    # along the long axis of the long faces there is room: 30 mm of roll on a 40 mm half
    long_face = np.array([[0.01, 0.005, 0.0], [-0.01, 0.005, 0.0]])
    roll = np.array([[0.0, 0.03, 0.0], [0.0, -0.03, 0.0]])
    assert stays_on_faces(HALF_M, 0, long_face, roll, 0.0)
    assert not stays_on_faces(HALF_M, 0, long_face, 1.5 * roll, 0.0)


def test_compensated_contacts_roll_to_the_planned_points():
    """Moved against the predicted rolling, the contacts roll onto the planned points (the
    face's own axis and the tip centres along the normals kept); a shift past the faces is
    clipped to COMPENSATE_SHARE of the half sizes."""
    normals = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])  # the long faces ±x
    points = np.array([[0.01, 0.004, 0.007], [-0.01, 0.004, 0.007]])
    shifts = np.array([[0.0, 0.006, -0.0005], [0.0, -0.006, 0.0005]])
    moved, tips = compensated_contacts(HALF_M, 0, points, normals, shifts, TIP_RADIUS_M)
    np.testing.assert_allclose(moved + shifts, points, atol=1e-15)
    np.testing.assert_allclose(tips, moved + TIP_RADIUS_M * normals, atol=1e-15)
    far = np.array([[0.0, 0.0, -0.01], [0.0, 0.0, 0.01]])
    moved, _ = compensated_contacts(HALF_M, 0, points, normals, far, TIP_RADIUS_M)
    np.testing.assert_allclose(moved[:, 2], [COMPENSATE_SHARE * HALF_M[2], -0.003], atol=1e-15)


@pytest.mark.parametrize("seed", range(5))
def test_shortest_turn_takes_a_onto_b_about_their_normal(seed):
    """shortest_turn(a, b) maps a onto b, turns about a × b (so leaves it fixed) by the angle
    between them, and is the identity for parallel vectors."""
    from wbc.trifinger.primitives import shortest_turn

    rng = np.random.default_rng(seed)
    a, b = (v / np.linalg.norm(v) for v in rng.normal(size=(2, 3)))
    R = shortest_turn(a, b)
    np.testing.assert_allclose(R @ a, b, atol=1e-12)
    n = np.cross(a, b) / np.linalg.norm(np.cross(a, b))
    np.testing.assert_allclose(R @ n, n, atol=1e-12)
    angle = np.linalg.norm(pin.log3(R))
    assert angle == pytest.approx(np.arccos(np.clip(a @ b, -1.0, 1.0)), abs=1e-9)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    np.testing.assert_array_equal(shortest_turn(a, a), np.eye(3))
