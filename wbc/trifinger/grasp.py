"""Finger placement: which finger goes on which face of the object, and where.

Cube (three fingers): three of the four vertical faces (the faces whose normals are closest
to horizontal) are covered. For a move, the face closest to the goal direction is left free, so
that the finger on the opposite face can push. For a rotation about a horizontal axis, the two
faces the axis passes through are covered (the fingers there form the rotation axis) and the
third finger takes one of the remaining faces.

Cuboid (two fingers): the two opposite long vertical faces are covered; the third finger rests.
At level 4 (:func:`plan_hinge_grasp`) the two fingers go on any pair of opposite faces (the
end faces for a turn about the long axis), the contacts offset from the face centres by
:func:`hinge_offset` so that the cuboid hangs from the line through them in the wanted
orientation.

Fingers are matched to faces by the smallest total misalignment between a face's outward normal
and the direction from the object towards the finger's side of the arena (all permutations are
tried: at most 4 x 6 candidates).

Contact points are face centres, raised where needed so that the fingertip sphere (centre
``tip_radius`` off the face) stays clear of the table.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass
from numbers import Real

import numpy as np

from wbc.errors import InvalidInput

__all__ = [
    "GraspPlan",
    "plan_grasp",
    "FINGER_AZIMUTHS_RAD",
    "face_normals_local",
    "finger_directions",
    "is_elongated",
    "hinge_offset",
    "plan_hinge_grasp",
]


def is_elongated(half_sizes) -> bool:
    """An elongated object (the cuboid): its longest half size [m] is over 1.5 times the
    middle one. It is grasped with two fingers on its long faces, the third resting."""
    half = np.sort(np.asarray(half_sizes, dtype=float))
    return bool(half[2] > 1.5 * half[1])


#: azimuth of each finger's knee (lower-link joint) at the home posture: its side of the arena [rad]
FINGER_AZIMUTHS_RAD = np.radians([69.2, -50.8, -170.8])
_FINGER_SIDE_RADIUS_M = 0.19
_TABLE_CLEARANCE_M = 0.004
_MAX_SHIFT = 0.7  # contact points stay within this fraction of the face's half height
_MOVE_THRESHOLD_M = 0.02
_DOWN_FACE_PENALTY = 6.0  # turn-aware grasp: extra cost per unit of downward face normal
_AWAY_FACE_PENALTY = 4.0  # turn-aware grasp: extra cost per unit of cos below _AWAY_COS
_AWAY_COS = 0.5  # turn-aware grasp: a face normal this aligned with its finger's side is fine
_BEHIND_FACE_PENALTY = 12.0  # turn-aware grasp: more per unit of cos below _BEHIND_COS
_BEHIND_COS = -0.1  # turn-aware grasp: a face turned this far from its finger: out of reach
_UNREACHABLE_PENALTY = 100.0  # with ``reach``: extra cost of a finger that cannot reach its face
_REACH_TOL_M = 0.004  # with ``reach``: a point is reachable when the IK ends this close [m]
_PREGRASP_M = 0.025  # with ``reach``: the pre-grasp point this far off the face is checked too [m]


@dataclass(frozen=True)
class GraspPlan:
    """Where the active fingers touch the object (object frame).

    Attributes:
        fingers: indices of the fingers in contact (2 or 3).
        resting: indices of the fingers that stay clear.
        normals_local: (n, 3) outward face normals, object frame.
        points_local: (n, 3) contact points on the faces [m], object frame.
        tips_local: (n, 3) fingertip centres at contact [m] (point + tip_radius · normal).
        cost: the placement's misalignment cost [-] (lower is better; see :func:`plan_grasp`).
        unreachable: how many of the fingers cannot reach their contact or pre-grasp point
            (0 unless :func:`plan_grasp` was given ``reach``).
    """

    fingers: tuple[int, ...]
    resting: tuple[int, ...]
    normals_local: np.ndarray
    points_local: np.ndarray
    tips_local: np.ndarray
    cost: float = 0.0
    unreachable: int = 0

    def tips_world(self, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
        """(n, 3) fingertip centres at contact in the world [m] for an object pose."""
        return position + self.tips_local @ rotation.T

    def normals_world(self, rotation: np.ndarray) -> np.ndarray:
        """(n, 3) outward face normals in the world."""
        return self.normals_local @ rotation.T


def face_normals_local() -> np.ndarray:
    """(6, 3) outward normals of a box in its frame: +x, −x, +y, −y, +z, −z."""
    eye = np.eye(3)
    return np.array([eye[0], -eye[0], eye[1], -eye[1], eye[2], -eye[2]])


def finger_directions(position: np.ndarray) -> np.ndarray:
    """(3, 2) unit directions in the table plane from the object towards each finger's side."""
    sides = _FINGER_SIDE_RADIUS_M * np.column_stack(
        [np.cos(FINGER_AZIMUTHS_RAD), np.sin(FINGER_AZIMUTHS_RAD)]
    )
    d = sides - position[:2]
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _best_assignment(
    faces: list[int], normals_xy: np.ndarray, directions: np.ndarray, penalty: np.ndarray
) -> tuple[float, tuple[int, ...]]:
    """Fingers for ``faces`` (in order) minimising Σ (1 − cos) misalignment (+ ``penalty``
    (6, 3) of each face-finger pair)."""
    best = (np.inf, ())
    for fingers in itertools.permutations(range(3), len(faces)):
        c = float(np.sum(1.0 - np.sum(normals_xy[faces] * directions[list(fingers)], axis=1)))
        c += float(np.sum(penalty[faces, list(fingers)]))
        if c < best[0]:
            best = (c, fingers)
    return best


def _best_assignment_turned(
    faces: list[int],
    nxy_start: np.ndarray,
    dir_start: np.ndarray,
    n_end: np.ndarray,
    dir_end: np.ndarray,
    penalty: np.ndarray,
) -> tuple[float, tuple[int, ...]]:
    """Fingers for ``faces`` minimising the misalignment at the start plus at the end of a
    turn (``n_end`` the (6, 3) face normals then), plus 2·|n_z| of each face at the end (a
    face turning up or down is hard to hold) and 6·max(0, −n_z) more for a face turning down
    (its finger ends under the object: the cube slides down off it, or sits on it when put
    down and tumbles when let go; a finger on a face turning up ends pressing on the top),
    plus 4·max(0, 0.5 − cos) + 12·max(0, −0.1 − cos) of each face whose normal at the start
    points away from its finger's side (cos of the angle between them; such a face is often
    out of reach)."""
    nxy_end = n_end[:, :2] / np.maximum(np.linalg.norm(n_end[:, :2], axis=1, keepdims=True), 1e-9)
    nz = n_end[faces, 2]
    vertical = float(np.sum(2.0 * np.abs(nz) + _DOWN_FACE_PENALTY * np.maximum(-nz, 0.0)))
    best = (np.inf, ())
    for fingers in itertools.permutations(range(3), len(faces)):
        f = list(fingers)
        cos_start = np.sum(nxy_start[faces] * dir_start[f], axis=1)
        c = float(np.sum(1.0 - cos_start))
        # a face turned away from its finger at the start is often out of its reach
        c += _AWAY_FACE_PENALTY * float(np.sum(np.maximum(_AWAY_COS - cos_start, 0.0)))
        c += _BEHIND_FACE_PENALTY * float(np.sum(np.maximum(_BEHIND_COS - cos_start, 0.0)))
        c += float(np.sum(1.0 - np.sum(nxy_end[faces] * dir_end[f], axis=1)))
        c += float(np.sum(penalty[faces, f]))
        if c + vertical < best[0]:
            best = (c + vertical, fingers)
    return best


def _check_reach_at_goal(reach, reach_at_goal, goal_position) -> None:
    """``reach_at_goal`` checks contacts at the goal: it needs ``reach`` and ``goal_position``."""
    if reach_at_goal is not None and (reach is None or goal_position is None):
        raise InvalidInput(
            "reach_at_goal needs reach and goal_position, got "
            f"reach={reach!r}, goal_position={goal_position!r}"
        )


def plan_grasp(
    half_sizes: np.ndarray,
    position: np.ndarray,
    rotation: np.ndarray,
    *,
    goal_position: np.ndarray | None = None,
    rotation_axis: np.ndarray | None = None,
    tip_radius: float = 0.01,
    n_fingers: int | None = None,
    low_contact: float = 0.0,
    hinge_height: float = 0.7,
    keep_goal_face_free: bool = False,
    turn: np.ndarray | None = None,
    final_rotation: np.ndarray | None = None,
    reach: Callable[[int, np.ndarray], np.ndarray] | None = None,
    reach_at_goal: Callable[[int, np.ndarray], np.ndarray] | None = None,
    goal_rotation: np.ndarray | None = None,
    min_facing_cos: float | None = None,
    pair_axis: int | None = None,
    press_m: float = 0.0,
) -> GraspPlan:
    """Choose the faces and fingers of a grasp.

    Args:
        half_sizes: (3,) object half sizes [m] along its axes.
        position: (3,) object centre [m], world.
        rotation: (3, 3) object orientation (world from object).
        goal_position: (3,) where the object should go [m] (the face towards it stays free).
        rotation_axis: (3,) world axis of a planned rotation; if it is horizontal, the two
            faces it passes through are covered.
        tip_radius: fingertip radius [m].
        n_fingers: 3 (cube grasp) or 2 (two long faces); default 3 for a cube, 2 for an
            object with one axis more than 1.5 times longer than the others.
        keep_goal_face_free: leave the face towards the goal free (for pushing the object
            along the table, as in the original method). False (the lifting grasp): all four
            choices of the free face are tried, and the fingers are matched to the faces by
            their directions at the start and at the goal (reach at both ends).
        turn: (3, 3) the world rotation the primitive applies (with ``rotation_axis``): the
            third finger goes on the face that this turn brings to the top (it ends pressing
            down on the top face instead of under the object).
        final_rotation: (3, 3) the object's orientation at the end of an in-hand turn (without
            ``rotation_axis``): the fingers are matched to the faces by their directions at
            the start and, with the turned normals, at ``goal_position``; the face that turns
            closest to vertical is left free.
        low_contact: how far below the face centre the contact points are, as a fraction
            of the face's half height (the tip stays clear of the table).
        hinge_height: the two-finger grasp of an elongated object (a cuboid): how far *above*
            the face centre the two contacts are, as a fraction of the face's half height
            (instead of ``low_contact``). Two point contacts cannot resist a moment about the
            line through them: the held object hangs from that line like a pendulum, stable
            only if the line passes above its centre of mass (through it, the object swings
            over and drops).
        reach: ``reach(finger, points) -> residuals``: how far [m] the fingertip of
            ``finger`` stays from each of ``points`` (k, 3) (world), e.g.
            :meth:`~wbc.trifinger.reach.FingerReach.residuals`. A finger whose contact point
            or pre-grasp point (``_PREGRASP_M`` off the face) it cannot reach (residual above
            ``_REACH_TOL_M``) costs ``_UNREACHABLE_PENALTY`` more;
            :attr:`GraspPlan.unreachable` counts such fingers in the plan chosen.
        reach_at_goal: as ``reach``, for the object at ``goal_position`` in the same
            orientation (the obstacle there): a finger that cannot reach its contact point
            moved with the object to the goal costs ``_UNREACHABLE_PENALTY`` more and counts
            in :attr:`GraspPlan.unreachable` (with ``reach``; needs ``goal_position``).
        goal_rotation: (3, 3) the object's orientation at ``goal_position`` for
            ``reach_at_goal`` (turned in the hand on the way); default ``rotation``.
        min_facing_cos: with ``reach``: a face whose horizontal normal makes a cosine below
            this with the direction towards a finger's side (where the object lies) is out of
            that finger's reach too (the IK alone lets a finger reach around the object to
            the far face, pushing it with the link).
        pair_axis: two fingers only: the body axis (0, 1 or 2) whose two faces they take
            (e.g. the cuboid's end faces, for sliding it along the table where no finger
            reaches a long face); default the vertical pair of the largest area.
        press_m: with ``reach``, the tip centre pressed this far [m] into the face is
            checked too (0: not checked). A finger that reaches its contact but cannot press
            on (a joint at its limit there) never trips its sensor, and Into times out.

    Raises:
        InvalidInput: bad sizes or n_fingers, ``reach_at_goal`` without ``reach`` and
            ``goal_position``, a ``pair_axis`` not in (0, 1, 2) or with three fingers, or
            whose faces are not vertical, a negative or non-finite ``press_m``.
    """
    half = np.asarray(half_sizes, dtype=float)
    if half.shape != (3,) or not np.all(half > 0):
        raise InvalidInput(f"half_sizes must be 3 positive lengths [m], got {half_sizes!r}")
    if not (np.isfinite(press_m) and press_m >= 0.0):
        raise InvalidInput(f"press_m must be a finite depth >= 0 [m], got {press_m!r}")
    elongated = is_elongated(half)
    if n_fingers is None:
        n_fingers = 2 if elongated else 3
    if n_fingers not in (2, 3):
        raise InvalidInput(f"n_fingers must be 2 or 3, got {n_fingers!r}")
    if not 0.0 <= hinge_height <= _MAX_SHIFT:
        raise InvalidInput(
            f"hinge_height must be in [0, {_MAX_SHIFT}] (a fraction of the face's half height), "
            f"got {hinge_height!r}"
        )
    if pair_axis is not None and (
        isinstance(pair_axis, bool)
        or not isinstance(pair_axis, (int, np.integer))
        or pair_axis not in (0, 1, 2)
        or n_fingers != 2
    ):
        raise InvalidInput(
            f"pair_axis must be 0, 1 or 2 (a body axis) with two fingers, got {pair_axis!r} "
            f"with n_fingers={n_fingers}"
        )
    _check_reach_at_goal(reach, reach_at_goal, goal_position)
    position = np.asarray(position, dtype=float)
    normals = face_normals_local()
    normals_w = normals @ rotation.T
    vertical = list(np.argsort(np.abs(normals_w[:, 2]))[:4])  # most horizontal normals
    nxy = normals_w[:, :2] / np.maximum(
        np.linalg.norm(normals_w[:, :2], axis=1, keepdims=True), 1e-9
    )
    directions = finger_directions(position)
    if goal_position is not None and not keep_goal_face_free:
        # the fingers must reach the faces at the start and at the goal: match them to the
        # mean of the two directions
        directions = directions + finger_directions(np.asarray(goal_position, dtype=float))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    axis_of = np.abs(normals).argmax(axis=1)

    candidates: list[list[int]] = []
    if n_fingers == 2:
        # the long faces: the vertical pair with the largest area
        pairs = {}
        for f in vertical:
            pairs.setdefault(axis_of[f], []).append(f)
        areas = {a: np.prod(np.delete(half, a)) for a, fs in pairs.items() if len(fs) == 2}
        if not areas:
            raise InvalidInput("no pair of opposite vertical faces: the object is not upright")
        if pair_axis is not None:
            if pair_axis not in areas:
                raise InvalidInput(
                    f"the faces of pair_axis={pair_axis} are not vertical; vertical pairs: "
                    f"{sorted(int(a) for a in areas)}"
                )
            candidates.append(pairs[pair_axis])
        else:
            largest = max(areas.values())
            # the largest pair; with ``reach`` every pair of that area (both pairs of a cube)
            long_axes = [a for a, area in areas.items() if area >= largest * (1.0 - 1e-9)]
            candidates += [pairs[a] for a in (long_axes if reach is not None else long_axes[:1])]
    elif rotation_axis is not None and abs(np.asarray(rotation_axis)[2]) < 0.5:
        ax = np.asarray(rotation_axis, dtype=float) / np.linalg.norm(rotation_axis)
        through = [f for f in vertical if abs(normals_w[f] @ ax) > 0.7]
        others = [f for f in vertical if f not in through]
        if turn is not None and others:
            up_after = [float((np.asarray(turn) @ normals_w[f])[2]) for f in others]
            others = [others[int(np.argmax(up_after))]]
        candidates = [through + [o] for o in others] if len(through) == 2 else []
    if not candidates:
        free_options = vertical
        if goal_position is not None and keep_goal_face_free:
            to_goal = np.asarray(goal_position, dtype=float)[:2] - position[:2]
            if np.linalg.norm(to_goal) > _MOVE_THRESHOLD_M:
                to_goal /= np.linalg.norm(to_goal)
                free_options = [max(vertical, key=lambda f: nxy[f] @ to_goal)]
        candidates = [[f for f in vertical if f != free] for free in free_options]

    # contact points of every face: below the face centre (the finger's lower link then
    # clears the object's top edge), but high enough that the tip sphere clears the table;
    # within the face
    points_all = normals * half[axis_of][:, None]
    z_all = position[2] + (points_all @ rotation.T)[:, 2]
    up_local = rotation.T @ np.array([0.0, 0.0, 1.0])
    drop = -hinge_height if n_fingers == 2 and elongated else low_contact
    for f in range(6):  # 6 faces
        in_face = up_local.copy()
        in_face[axis_of[f]] = 0.0  # the face's most vertical in-plane direction
        norm = np.linalg.norm(in_face)
        if norm < 1e-6:
            continue
        in_face /= norm
        rise = float(in_face @ up_local)  # height gained per metre along in_face
        reach_f = float(np.abs(in_face) @ np.where(np.arange(3) == axis_of[f], 0.0, half))
        wanted_z = max(z_all[f] - drop * reach_f * rise, tip_radius + _TABLE_CLEARANCE_M)
        limit = _MAX_SHIFT * reach_f
        shift = np.clip((wanted_z - z_all[f]) / max(rise, 1e-3), -limit, limit)
        points_all[f] += shift * in_face
    tips_all = points_all + tip_radius * normals

    penalty = np.zeros((6, 3))
    unreachable = np.zeros((6, 3), dtype=bool)
    if reach is not None:
        faces_used = sorted({f for faces in candidates for f in faces})
        tips_w = position + tips_all[faces_used] @ rotation.T
        pre_w = tips_w + _PREGRASP_M * normals_w[faces_used]
        points = np.concatenate([tips_w, pre_w])
        if press_m > 0.0:  # the tip pressed press_m into the face too
            points = np.concatenate([points, tips_w - press_m * normals_w[faces_used]])
        if reach_at_goal is not None and goal_rotation is None:
            # moved along with the object (kept in this form: the same bits as before)
            tips_goal = tips_w + (np.asarray(goal_position, dtype=float) - position)
        elif reach_at_goal is not None:
            R_goal = np.asarray(goal_rotation, dtype=float)
            tips_goal = np.asarray(goal_position, dtype=float) + tips_all[faces_used] @ R_goal.T
        for i in range(3):
            res = np.asarray(reach(i, points), dtype=float).reshape(-1, len(faces_used))
            unreachable[faces_used, i] = res.max(axis=0) > _REACH_TOL_M
            if min_facing_cos is not None:
                facing = nxy[faces_used] @ finger_directions(position)[i]
                unreachable[faces_used, i] |= facing < min_facing_cos
            if reach_at_goal is not None:
                res_goal = np.asarray(reach_at_goal(i, tips_goal), dtype=float)
                unreachable[faces_used, i] |= res_goal > _REACH_TOL_M
        penalty = _UNREACHABLE_PENALTY * unreachable

    turned = None
    if final_rotation is not None and rotation_axis is None:
        turned = normals @ np.asarray(final_rotation, dtype=float).T
        dir_start = finger_directions(position)
        end = position if goal_position is None else np.asarray(goal_position, dtype=float)
        dir_end = finger_directions(end)
    best = (np.inf, (), [])
    for faces in candidates:
        if turned is None:
            c, fingers = _best_assignment(faces, nxy, directions, penalty)
        else:
            c, fingers = _best_assignment_turned(faces, nxy, dir_start, turned, dir_end, penalty)
        if c < best[0]:
            best = (c, fingers, faces)
    cost, fingers, faces = best
    order = np.argsort(fingers)  # keep the fingers in index order
    fingers = tuple(int(fingers[k]) for k in order)
    faces = [faces[k] for k in order]
    n_bad = int(np.sum(unreachable[faces, list(fingers)]))
    n_local = normals[faces]
    resting = tuple(i for i in range(3) if i not in fingers)
    return GraspPlan(
        fingers,
        resting,
        n_local,
        points_all[faces],
        tips_all[faces],
        float(cost),
        n_bad,
    )


def hinge_offset(
    half_sizes, axis: int, up_local, max_share: float = _MAX_SHIFT
) -> tuple[np.ndarray, float]:
    """The two-finger hinge of an elongated object on its faces ±``axis`` that lets it hang
    with the body direction ``up_local`` (3,) straight up: the contacts are offset from the
    face centres along ``up_local`` with its ``axis`` component removed (the object hangs
    from the line through them with its centre of mass straight below it, whatever the
    fingers do with that line).

    Args:
        half_sizes: (3,) object half sizes [m].
        axis: the body axis (0, 1, 2) of the two faces.
        up_local: (3,) the body direction that should point up while held.
        max_share: the offset at most this share of the face's half sizes along each of
            its two directions, in (0, 1] [-] (default 0.7). The hang does not depend on the
            offset's length, only its direction: a shorter one keeps the contacts further
            from the face's edges and hangs the object with less restoring moment.

    Returns:
        (offset (3,) [m] in the object frame, within ``max_share`` of the face's half sizes,
        and its unit direction's length before normalising [-]: 0 when ``up_local`` is along
        ``axis``, where no offset makes it hang that way).

    Raises:
        InvalidInput: an axis not in (0, 1, 2), bad sizes, a zero ``up_local``, a
            ``max_share`` not in (0, 1].
    """
    half = np.asarray(half_sizes, dtype=float)
    if half.shape != (3,) or not np.all(half > 0):
        raise InvalidInput(f"half_sizes must be 3 positive lengths [m], got {half_sizes!r}")
    if axis not in (0, 1, 2):
        raise InvalidInput(f"axis must be 0, 1 or 2 (a body axis), got {axis!r}")
    if isinstance(max_share, bool) or not (isinstance(max_share, Real) and 0.0 < max_share <= 1.0):
        raise InvalidInput(
            f"max_share must be in (0, 1] (a share of the face's half sizes), got {max_share!r}"
        )
    u = np.array(up_local, dtype=float).reshape(-1)
    if u.shape != (3,) or not np.linalg.norm(u) > 1e-9:
        raise InvalidInput(f"up_local must be a nonzero 3-vector, got {up_local!r}")
    u = u / np.linalg.norm(u)
    u[axis] = 0.0
    n = float(np.linalg.norm(u))
    if n < 1e-9:
        return np.zeros(3), 0.0
    u /= n
    others = [i for i in range(3) if i != axis]
    scale = min(max_share * half[i] / max(abs(u[i]), 1e-9) for i in others)
    return scale * u, n


def plan_hinge_grasp(
    half_sizes: np.ndarray,
    position: np.ndarray,
    rotation: np.ndarray,
    axis: int,
    offset_local: np.ndarray,
    *,
    tip_radius: float = 0.01,
    goal_position: np.ndarray | None = None,
    goal_rotation: np.ndarray | None = None,
    reach: Callable[[int, np.ndarray], np.ndarray] | None = None,
    reach_at_goal: Callable[[int, np.ndarray], np.ndarray] | None = None,
) -> GraspPlan:
    """Two fingers on the faces ±``axis`` of an elongated object, the contacts at the face
    centres + ``offset_local`` (a hinge, see :func:`hinge_offset`); the third finger rests.

    The pair of fingers is the one with the least misalignment between the faces' normals
    and the fingers' sides at the start and (with ``goal_position`` / ``goal_rotation``) at the
    goal, plus ``_UNREACHABLE_PENALTY`` for each finger that ``reach`` cannot bring to its
    contact or pre-grasp point here, or ``reach_at_goal`` to its contact at the goal pose.

    Raises:
        InvalidInput: an axis not in (0, 1, 2), an offset outside the face, ``reach_at_goal``
            without ``reach`` and ``goal_position``.
    """
    half = np.asarray(half_sizes, dtype=float)
    if axis not in (0, 1, 2):
        raise InvalidInput(f"axis must be 0, 1 or 2 (a body axis), got {axis!r}")
    offset = np.asarray(offset_local, dtype=float).reshape(-1)
    if offset.shape != (3,) or np.any(np.abs(np.delete(offset, axis)) > np.delete(half, axis)):
        raise InvalidInput(
            f"offset_local must be a 3-vector [m] within the faces' half sizes "
            f"{np.delete(half, axis)!r}, got {offset_local!r}"
        )
    _check_reach_at_goal(reach, reach_at_goal, goal_position)
    position = np.asarray(position, dtype=float)
    rotation = np.asarray(rotation, dtype=float)
    normals = face_normals_local()[[2 * axis, 2 * axis + 1]]
    points = normals * half[axis] + np.where(np.arange(3) == axis, 0.0, offset)
    tips = points + tip_radius * normals
    # the contacts stay clear of the table where the object lies
    tips_w = position + tips @ rotation.T
    pre_w = tips_w + _PREGRASP_M * (normals @ rotation.T)
    end_rot = rotation if goal_rotation is None else np.asarray(goal_rotation, dtype=float)
    end_pos = position if goal_position is None else np.asarray(goal_position, dtype=float)
    tips_goal = end_pos + tips @ end_rot.T

    def misalignment(n_world: np.ndarray, at: np.ndarray) -> np.ndarray:
        nxy = n_world[:, :2] / np.maximum(np.linalg.norm(n_world[:, :2], axis=1)[:, None], 1e-9)
        return 1.0 - nxy @ finger_directions(at).T  # (2 faces, 3 fingers)

    cost = misalignment(normals @ rotation.T, position) + misalignment(normals @ end_rot.T, end_pos)
    bad = np.zeros((2, 3), dtype=bool)
    if reach is not None:
        for i in range(3):
            res = np.asarray(reach(i, np.concatenate([tips_w, pre_w])), dtype=float)
            bad[:, i] = res.reshape(2, -1).max(axis=0) > _REACH_TOL_M
            if reach_at_goal is not None:
                bad[:, i] |= np.asarray(reach_at_goal(i, tips_goal), dtype=float) > _REACH_TOL_M
    cost = cost + _UNREACHABLE_PENALTY * bad
    best = (np.inf, (0, 1))
    for fingers in itertools.permutations(range(3), 2):
        c = float(cost[0, fingers[0]] + cost[1, fingers[1]])
        if c < best[0]:
            best = (c, fingers)
    c, fingers = best
    order = np.argsort(fingers)
    fingers_sorted = tuple(int(fingers[k]) for k in order)
    n_bad = int(sum(bad[k, fingers[k]] for k in range(2)))
    return GraspPlan(
        fingers_sorted,
        tuple(i for i in range(3) if i not in fingers),
        normals[order],
        points[order],
        tips[order],
        c,
        n_bad,
    )
