"""The cuboid at level 4: hang it from a hinge in the goal orientation, roll it first, nudge it.

Two point contacts cannot resist a moment about the line through them, so a cuboid held by
two fingers hangs from that line like a pendulum: its centre of mass comes to rest straight
below it. The level-4 cuboid uses that swing to set its orientation:

* **Hinge grasp** (:func:`hinge_options`): both contacts are offset from the face centres along
  the goal's up direction (:func:`~wbc.trifinger.grasp.hinge_offset`), so that, hung from the
  line through them, the cuboid rests in the goal orientation. The faces must be vertical
  where it lies, the line within asin(:data:`HINGE_TILT_SIN`) of level at the goal and turned
  about the vertical by at most :data:`HINGE_MAX_YAW_RAD` on the way, the swing as it comes off
  the table at most :data:`HINGE_MAX_SWING_RAD` (:data:`PIVOT_MAX_SWING_RAD` when the state
  machine first stands it up about an edge), the fingertips clear of the table. The QP
  commands no moment about the line
  (:attr:`~wbc.trifinger.controller.TriFingerController.hinge_free`).
* **Roll first** (:func:`roll_options`) when no hinge fits where it lies: hung from its end
  faces, offset towards the face that should come up, it rolls 90 deg about its long axis onto
  the next long face as it comes off the table (and may be turned up to 90 deg about the
  vertical), then is put down; the next grasp is the goal hinge.
* **Rolling** (:func:`swung_rotation`, :func:`rolling_shifts`, :func:`stays_on_faces`): the
  fingertips are spheres on fingers that turn them only as their joints go, so when the
  line through them turns in the hand (across itself; its swing about itself only spins the
  tips), they roll on the faces and the contacts move by the tip radius times the turn of
  the object relative to the tip. On a 20 mm end face a ~80 deg turn rolled a contact
  12 mm, over the edge: the drops of goals 13 and 19. The state machine rejects a hinge or
  a roll whose contacts would roll more than :data:`ROLL_PAST_EDGE_M` past a face's edge.
* **Nudge** (:func:`nudge_candidates`, :class:`Nudge`): at the goal, the contacts' friction
  holds the angle about the line, and the fingertips roll on the faces on the way, so the
  hinge is not quite where it was planned. If the cuboid hangs more than :data:`NUDGE_RAD` off
  the goal about the line, the resting finger pushes a face point along the arc about the line
  that turns it by the error, then stays there as a stop (given up if the error grows by
  :data:`NUDGE_WORSE_RAD` past its best); or, pressing (``press_m``), it goes straight into
  the face until its sensor feels it, and the state machine adds its contact to the grasp.

Everything here is geometry on the estimated pose (no plant, no QP): the state machine
(:mod:`wbc.trifinger.fsm`) checks reach and drives the controller.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbc.errors import InvalidInput

from .grasp import face_normals_local, hinge_offset
from .primitives import MinJerk, level_rotation, shortest_turn

__all__ = [
    "HINGE_MAX_SWING_RAD",
    "HINGE_LAST_SWING_RAD",
    "PIVOT_MAX_SWING_RAD",
    "HINGE_MAX_YAW_RAD",
    "HINGE_OFFSET_SHARE",
    "HINGE_TILT_SIN",
    "NUDGE_RAD",
    "NUDGES",
    "NUDGE_WORSE_RAD",
    "NUDGE_CLEARANCE_M",
    "NUDGE_PRESS_M",
    "ROLL_HEIGHT_M",
    "ROLL_PAST_EDGE_M",
    "COMPENSATE_SHARE",
    "MAX_ROLLS",
    "hinge_options",
    "roll_options",
    "hinge_error",
    "swung_rotation",
    "rolling_shifts",
    "stays_on_faces",
    "compensated_contacts",
    "nudge_candidates",
    "Nudge",
    "SWING_DAMPING_RATIO",
    "swing_state",
    "swing_gains",
]

HINGE_FACE_SIN = 0.3  #: its faces this close to vertical where it lies [-]
HINGE_TILT_SIN = 0.8  #: the line through it this close to level at the goal [-]
HINGE_MIN_SHARE = 0.3  #: the goal's up direction this far off the line [-]
#: hinge and roll contacts at most this share of their face's half sizes off its centre [-].
#: A shorter offset hangs it the same way with more face left to roll on before an edge, but
#: no share measured better (L4 cuboid, mean cost on goals 40-59 / 60-99): 0.4 0.293 / -,
#: 0.5 0.140 / -, 0.6 0.118 / 0.185, 0.7 0.175 / 0.180 (0.5 on goals 0-19 / 20-39: 0.169 /
#: 0.178 against 0.067 / 0.195). One goal's cost moves between ~0.01 and ~0.5 on any change.
HINGE_OFFSET_SHARE = 0.7
HINGE_TABLE_M = 0.004  #: the tip spheres clear the table by this [m]
HINGE_MAX_SWING_RAD = float(np.radians(65.0))  #: at most this swing as it leaves the table
HINGE_LAST_SWING_RAD = float(np.radians(80.0))  #: ... when no roll helps
#: the swing allowed when the cuboid is first stood up about its far bottom edge, so that it
#: comes off the table already hanging at rest (the state machine's pivot) [rad]
PIVOT_MAX_SWING_RAD = float(np.radians(95.0))
HINGE_MAX_YAW_RAD = float(np.radians(100.0))  #: the line turned at most this much [rad]
NUDGE_RAD = 0.1  #: hung this far off the goal about its hinge: nudge it [rad]
NUDGES = 2  #: at most this many nudges per grasp
NUDGE_WORSE_RAD = 0.1  #: a nudge that leaves it this much worse is given up [rad]
NUDGE_SHIFT = 0.6  #: nudge points this far along the face (of its half sizes) [-]
NUDGE_CLEARANCE_M = 0.01  #: the nudging tip comes in from this far off the face [m]
NUDGE_PRESS_M = 0.002  #: ... and pushes along an arc this far inside it [m]
ROLL_RISE = 0.6  #: the roll hinge's up direction (1, 0, this) in the end face [-]
ROLL_HEIGHT_M = 0.04  #: the centre's height while it rolls [m]
MAX_ROLLS = 2  #: at most this many rolls onto another long face per episode
#: the rolled contacts at most this far past a face's edge [m]: a 10 mm tip sphere slips
#: off the edge 6.2 mm past it (the edge's normal then leaves the friction cone of μ 0.8),
#: plus 4 mm of the prediction's error
ROLL_PAST_EDGE_M = 0.010
COMPENSATE_SHARE = 0.8  #: compensated contacts within this share of a face's half sizes
#: the damping ratio the swing about the hinge line is given (:func:`swing_gains`) [-]
SWING_DAMPING_RATIO = 0.4

_Z = np.array([0.0, 0.0, 1.0])


def swung_rotation(axis: int, rotation0: np.ndarray, rotation1: np.ndarray) -> np.ndarray:
    """The orientation (3, 3) on the way from ``rotation0`` to ``rotation1`` of an object
    hung from a line along its body ``axis`` once it has swung about that line (the line
    still as at ``rotation0``): ``rotation1`` turned back by the shortest turn of the line
    from ``rotation0`` to ``rotation1``; from there to ``rotation1`` it turns across the
    line only.

    Raises:
        InvalidInput: an axis not in (0, 1, 2).
    """
    if axis not in (0, 1, 2):
        raise InvalidInput(f"axis must be 0, 1 or 2 (a body axis), got {axis!r}")
    rotation1 = np.asarray(rotation1, dtype=float)
    return shortest_turn(rotation1[:, axis], np.asarray(rotation0)[:, axis]) @ rotation1


def rolling_shifts(
    tip_radius: float,
    normals_local: np.ndarray,
    rotation0: np.ndarray,
    rotation1: np.ndarray,
    tip_rotations0: np.ndarray,
    tip_rotations1: np.ndarray,
) -> np.ndarray:
    """How far spherical fingertips (``tip_radius`` [m]) on the faces of outward normals
    ``normals_local`` (n, 3) roll (object frame, (n, 3) [m]) while the object turns from
    ``rotation0`` to ``rotation1`` and the tips' frames from ``tip_rotations0`` to
    ``tip_rotations1`` (n, 3, 3) (world): rolling without slipping, the contact moves by
    ``r θ × n``, θ the turn of the tip relative to the object (object frame).

    With the tips' frames from the fingers' kinematics this predicted the contacts' drift on
    cuboid L4 goals 0 and 19 within 2-4 mm (up to 17 mm of drift; the tips held fixed in the
    world instead: 8 mm off on goal 0)."""
    out = np.empty((len(normals_local), 3))
    for k, n in enumerate(np.asarray(normals_local, dtype=float)):
        q0 = rotation0.T @ tip_rotations0[k]
        q1 = rotation1.T @ tip_rotations1[k]
        out[k] = tip_radius * np.cross(pin.log3(q1 @ q0.T), n)
    return out


def stays_on_faces(
    half: np.ndarray,
    axis: int,
    points_local: np.ndarray,
    shifts: np.ndarray,
    past_edge_m: float = ROLL_PAST_EDGE_M,
) -> bool:
    """True if the contacts ``points_local`` (n, 3) [m] on the faces ±``axis`` of a box of
    half sizes ``half`` [m], moved by ``shifts`` (n, 3) [m] (:func:`rolling_shifts`), stay
    on their faces or at most ``past_edge_m`` [m] past their edges."""
    others = [i for i in range(3) if i != axis]
    moved = np.asarray(points_local, dtype=float) + np.asarray(shifts, dtype=float)
    return bool(np.all(np.abs(moved[:, others]) <= np.asarray(half)[others] + past_edge_m))


def compensated_contacts(
    half: np.ndarray,
    axis: int,
    points_local: np.ndarray,
    normals_local: np.ndarray,
    shifts: np.ndarray,
    tip_radius: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Contacts on the faces ±``axis`` (half sizes ``half`` [m]) moved against their
    predicted rolling ``shifts`` (n, 3) [m] (:func:`rolling_shifts`), so that they roll to
    ``points_local`` (n, 3) [m]; kept within :data:`COMPENSATE_SHARE` of the faces' half
    sizes. Returns (contact points (n, 3) [m], tip centres (n, 3) [m]: points +
    ``tip_radius`` · ``normals_local``), object frame."""
    others = [i for i in range(3) if i != axis]
    points = np.asarray(points_local, dtype=float) - np.asarray(shifts, dtype=float)
    points[:, axis] = np.asarray(points_local, dtype=float)[:, axis]
    limit = COMPENSATE_SHARE * np.asarray(half, dtype=float)[others]
    points[:, others] = np.clip(points[:, others], -limit, limit)
    return points, points + tip_radius * np.asarray(normals_local, dtype=float)


def hinge_options(
    half: np.ndarray,
    tip_radius: float,
    rotation: np.ndarray,
    position: np.ndarray,
    goal_rotation: np.ndarray,
    max_swing: float = HINGE_MAX_SWING_RAD,
) -> list[tuple[float, int, np.ndarray]]:
    """The goal hinges of the cuboid (half sizes ``half`` [m]) resting at ``rotation``,
    ``position`` [m]: on a pair of faces vertical there, the line through the contacts within
    asin(:data:`HINGE_TILT_SIN`) of level at ``goal_rotation`` and turned by at most
    :data:`HINGE_MAX_YAW_RAD` about the vertical on the way, the contacts high enough for tips
    of ``tip_radius`` [m] to clear the table, the swing as it comes off the table at most
    ``max_swing`` [rad].

    Returns:
        (score, body axis of the line, contact offset (3,) [m]) per hinge, lowest score first;
        the score is the swing + the line's yaw / 2 [rad].
    """
    up_goal = goal_rotation.T @ _Z
    out = []
    for axis in range(3):
        if abs(rotation[2, axis]) > HINGE_FACE_SIN or abs(goal_rotation[2, axis]) > HINGE_TILT_SIN:
            continue  # top / bottom faces where it lies; one finger under the other at the goal
        offset, share = hinge_offset(half, axis, up_goal, HINGE_OFFSET_SHARE)
        rise = float(rotation[2] @ offset)
        if share < HINGE_MIN_SHARE or position[2] + rise < tip_radius + HINGE_TABLE_M:
            continue  # no offset hangs it so, or the tips would hit the table
        swing = float(np.arccos(np.clip(rise / np.linalg.norm(offset), -1.0, 1.0)))
        d0, d1 = rotation[:2, axis], goal_rotation[:2, axis]
        yaw = abs(float(np.arctan2(d0[0] * d1[1] - d0[1] * d1[0], d0 @ d1)))
        if swing <= max_swing and yaw <= HINGE_MAX_YAW_RAD:
            out.append((swing + 0.5 * yaw, axis, offset))
    return sorted(out, key=lambda o: o[0])


def roll_options(
    half: np.ndarray,
    tip_radius: float,
    rotation: np.ndarray,
    position: np.ndarray,
    goal_rotation: np.ndarray,
    rolls: int = 1,
    max_swing: float = HINGE_MAX_SWING_RAD,
) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """Regrasps that set the cuboid (resting at ``rotation``, ``position`` [m]) down in a
    face-up orientation from which there is a goal hinge (:func:`hinge_options`, a swing of
    at most ``max_swing`` [rad]): rolled
    about its long axis onto the next long face (90 deg either way) or not, and turned about
    the vertical by at most 90 deg (15 deg steps). Hung from its end faces, the contacts are
    offset towards the face that comes up and :data:`ROLL_RISE` up (the tips clear the
    table): it swings over as it comes off the table.

    With ``rolls`` >= 2 and no such regrasp (the goal needs the face that is down now on
    top), the first of two 90-deg rolls (no turn about the vertical) after which one of
    ``rolls`` - 1 more leads to a goal hinge.

    Returns:
        (score, contact offset (3,) [m] on the end faces, orientation (3, 3) to set it down
        in), lowest score first (the hinge's score + roll / 4 + yaw / 2 [rad], summed over
        the rolls); empty if it stands on an end face or no regrasp leads to a hinge.
    """
    long = int(np.argmax(half))
    if abs(rotation[2, long]) > HINGE_FACE_SIN:
        return []  # on an end face
    up_now = rotation.T @ _Z
    options = []
    for sign in (1.0, -1.0, 0.0):
        rolled = level_rotation(pin.exp3(rotation[:, long] * sign * np.pi / 2) @ rotation)
        k = int(np.argmax(np.abs(rolled[2])))
        side = np.zeros(3)
        side[k] = np.sign(rolled[2, k])  # the body axis that comes up
        offset, _ = hinge_offset(
            half, long, side + (ROLL_RISE if sign else 1.0) * up_now, HINGE_OFFSET_SHARE
        )
        for yaw in np.radians(np.arange(-90.0, 90.1, 15.0)):
            if sign == 0.0 and yaw == 0.0:
                continue  # no turn: not a regrasp
            end = pin.exp3(_Z * yaw) @ rolled
            hinges = hinge_options(half, tip_radius, end, position, goal_rotation, max_swing)
            if hinges:
                score = hinges[0][0] + 0.25 * abs(sign) * np.pi / 2 + 0.5 * abs(yaw)
                options.append((score, offset, end))
    if not options and rolls > 1:
        for sign in (1.0, -1.0):
            rolled = level_rotation(pin.exp3(rotation[:, long] * sign * np.pi / 2) @ rotation)
            then = roll_options(
                half, tip_radius, rolled, position, goal_rotation, rolls - 1, max_swing
            )
            if then:
                k = int(np.argmax(np.abs(rolled[2])))
                side = np.zeros(3)
                side[k] = np.sign(rolled[2, k])
                offset, _ = hinge_offset(half, long, side + ROLL_RISE * up_now, HINGE_OFFSET_SHARE)
                options.append((0.25 * np.pi / 2 + then[0][0], offset, rolled))
    return sorted(options, key=lambda o: o[0])


def hinge_error(
    tips: np.ndarray, rotation: np.ndarray, goal_rotation: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    """The orientation error from ``rotation`` to ``goal_rotation`` about the line through
    the two grasping fingertips ``tips`` (2, 3) [m]: (error [rad], the line's unit direction
    (3,), its midpoint (3,) [m])."""
    d = tips[1] - tips[0]
    d /= max(float(np.linalg.norm(d)), 1e-9)
    e = pin.log3(goal_rotation @ rotation.T)
    return float(e @ d), d, tips.mean(axis=0)


def nudge_candidates(
    half: np.ndarray,
    tip_radius: float,
    position: np.ndarray,
    rotation: np.ndarray,
    hinge_normals_local: np.ndarray,
    error_rad: float,
    direction: np.ndarray,
    midpoint: np.ndarray,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Where a fingertip can push the hung cuboid (at ``position`` [m], ``rotation``) to turn
    it about its hinge line (unit ``direction``, through ``midpoint`` [m]) by ``error_rad``:
    the points on the faces other than the hinge's (``hinge_normals_local``) and not turned
    down, at the face centres and ±:data:`NUDGE_SHIFT` of the half sizes along the face,
    whose inward push has a moment about the line of the error's sign.

    Returns:
        (tip centre (3,) [m], outward face normal (3,)) in the object frame, the largest
        moment per newton first.
    """
    hinge_axes = {int(np.argmax(np.abs(n))) for n in hinge_normals_local}
    candidates = []
    for face, n in enumerate(face_normals_local()):
        axis = face // 2
        n_w = rotation @ n
        if axis in hinge_axes or n_w[2] < -0.3:
            continue  # a hinge face, or under the object
        others = [i for i in range(3) if i != axis]
        for a in (-1.0, 0.0, 1.0):
            for b in (-1.0, 0.0, 1.0):
                p = n * half[axis]
                p[others[0]] += a * NUDGE_SHIFT * half[others[0]]
                p[others[1]] += b * NUDGE_SHIFT * half[others[1]]
                moment = float(direction @ np.cross(position + rotation @ p - midpoint, -n_w))
                if moment * error_rad > 0.0:
                    candidates.append((abs(moment), p + tip_radius * n, n))
    return [(tip, n) for _, tip, n in sorted(candidates, key=lambda c: -c[0])]


class Nudge:
    """One nudge of the resting fingertip: over the face, to it, and along the arc about the
    hinge line, then it stays there as a stop; it backs off if the error grows.

    Built by :meth:`plan`. Each :meth:`update` gives the fingertip's target (position,
    velocity, acceleration) on minimum-jerk legs, or None once it has backed off.

    Attributes:
        legs: (end point (3,) [m], speed [m/s]) of each leg, in order.
        best_rad: the smallest orientation error to the goal seen so far [rad].
        retracting: the nudge was given up; the tip backs off the face.
    """

    def __init__(self, legs, normal_local: np.ndarray, error_rad: float, *, give_up: bool = True):
        self.legs = [(np.asarray(p, dtype=float), float(s)) for p, s in legs]
        self.normal_local = np.asarray(normal_local, dtype=float)
        #: back off when the error grows by NUDGE_WORSE_RAD past its best (False: never)
        self.give_up = bool(give_up)
        self.best_rad = float(error_rad)
        self.retracting = False
        self._leg = -1
        self._traj: MinJerk | None = None

    @classmethod
    def plan(
        cls,
        tip_local: np.ndarray,
        normal_local: np.ndarray,
        position: np.ndarray,
        rotation: np.ndarray,
        half: np.ndarray,
        hinge: tuple[float, np.ndarray, np.ndarray],
        speed_mps: float,
        error_rad: float,
        above_m: float,
        press_m: float | None = None,
        press_speed_mps: float = 0.02,
    ) -> Nudge:
        """The legs of a nudge at the face point ``tip_local`` (normal ``normal_local``,
        object frame; :func:`nudge_candidates`) of the cuboid at ``position`` [m],
        ``rotation``, half sizes ``half`` [m]: above the pre-push point (``above_m`` [m] over
        the object's top), down to it (:data:`NUDGE_CLEARANCE_M` off the face) at
        ``speed_mps``, onto the face at 0.05 m/s, then along the arc that turns the face point
        (:data:`NUDGE_PRESS_M` inside it) about the hinge line by its error at 0.02 m/s; or,
        with ``press_m`` [m], that last leg goes straight into the face, ``press_m`` deep, at
        ``press_speed_mps`` (the tip's position task pushes by its error, so the target goes
        inside until the fingertip sensor feels the face: the state machine then adds the
        contact to the grasp), and the nudge is never given up (the hung cuboid swings by
        more than NUDGE_WORSE_RAD while the tip comes over: L4 goal 3, ±12 deg).
        ``hinge``: :func:`hinge_error`; ``error_rad``: the orientation error to the goal
        now."""
        err, d, mid = hinge
        tip_w = position + rotation @ tip_local
        n_w = rotation @ normal_local
        pre = tip_w + NUDGE_CLEARANCE_M * n_w
        top = position[2] + float(np.abs(rotation[2]) @ half)
        above = np.r_[pre[:2], max(pre[2], top + above_m)]
        if press_m is None:
            last = (mid + pin.exp3(d * err) @ (tip_w - NUDGE_PRESS_M * n_w - mid), 0.02)
        else:
            last = (tip_w - float(press_m) * n_w, float(press_speed_mps))
        legs = [(above, speed_mps), (pre, speed_mps), (tip_w, 0.05), last]
        return cls(legs, normal_local, error_rad, give_up=press_m is None)

    @property
    def on_face(self) -> bool:
        """The tip is on its way onto the face, on it, or backing off it (the legs after the
        pre-push point)."""
        return self.retracting or self._leg >= 2

    @property
    def pressing(self) -> bool:
        """The tip is on its last leg onto or into the face (not backing off)."""
        return not self.retracting and self._leg >= 3

    def update(self, t: float, tip: np.ndarray, rotation: np.ndarray, error_rad: float):
        """The fingertip target at time ``t`` [s] for the tip now at ``tip`` [m], the cuboid
        at ``rotation`` and ``error_rad`` [rad] off the goal: (p, v, a) (3,) each, or None
        once the nudge has backed off the face."""
        self.best_rad = min(self.best_rad, error_rad)
        traj = self._traj
        worse = error_rad > self.best_rad + NUDGE_WORSE_RAD
        if self.give_up and not self.retracting and worse:
            # the push turned (or slid) it further off: off the face
            self.retracting, self._leg = True, len(self.legs)
            away = tip + NUDGE_CLEARANCE_M * (rotation @ self.normal_local)
            self.legs.append((away, 0.1))
            self._traj = traj = MinJerk.with_speed(tip, away, t, 0.1, 0.2)
        if self._leg < 0 or traj.done(t):
            self._leg += 1
            if self.retracting and self._leg >= len(self.legs):
                return None
            if self._leg >= len(self.legs):
                self._leg = len(self.legs) - 1  # done: it stays there, a stop
            end, speed = self.legs[self._leg]
            start = tip if self._leg == 0 else traj.end
            self._traj = traj = MinJerk.with_speed(start, end, t, speed, 0.2)
        return traj(t)


def swing_state(
    center: np.ndarray,
    tips: np.ndarray,
    angular_velocity: np.ndarray,
    gravity_mps2: float = 9.81,
) -> tuple[np.ndarray, float, float, float, np.ndarray, float] | None:
    """The swing of an object hung from the line through two fingertips ``tips`` (2, 3) [m],
    its centre of mass at ``center`` (3,) [m], turning at ``angular_velocity`` (3,) [rad/s].

    Returns:
        (u, θ, θ̇, l, d, g⊥): u (3,) the horizontal unit direction across the line in which
        a force at the line turns the object by +θ about d; θ [rad] the swing about the line
        direction d (3,) from hanging straight down; θ̇ = ω·d [rad/s]; l [m] the distance of
        the centre from the line; g⊥ [m/s²] the part of gravity across the line. None when
        the line is within 0.1 rad of vertical or the centre within 0.5 mm of the line
        (then gravity does not swing it).
    """
    d = tips[1] - tips[0]
    d = d / max(float(np.linalg.norm(d)), 1e-12)
    z_across = _Z - d[2] * d
    g_share = float(np.linalg.norm(z_across))
    if g_share < 0.1:
        return None
    z_across /= g_share
    u = np.cross(d, z_across)
    mid = tips.mean(axis=0)
    r = center - mid
    r = r - (r @ d) * d  # from the line to the centre, across the line
    length = float(np.linalg.norm(r))
    if length < 5e-4:
        return None
    theta = float(np.arctan2(-(r @ u), -(r @ z_across)))
    return u, theta, float(angular_velocity @ d), length, d, gravity_mps2 * g_share


def swing_gains(
    mass_kg: float,
    inertia_kgm2: float,
    length_m: float,
    gravity_mps2: float,
    kp: float,
    kd: float,
    damping_ratio: float = SWING_DAMPING_RATIO,
) -> np.ndarray:
    """State feedback (4,) ``F = −K [x, ẋ, θ, θ̇]`` [N] for an object (``mass_kg``, moment
    of inertia ``inertia_kgm2`` about the axis through its centre along the line) hung
    ``length_m`` below a line, with a force F across the line applied at the line; x [m]
    is the centre's position error across the line, θ [rad] its swing from straight down.

    Linearised, with ω² = m g l / I: ``m ẍ = F`` and ``I θ̈ = −m g l θ + l F``. A position
    PD ``F = −m (kp x + kd ẋ)`` alone leaves the swing undamped (±jω), and two point
    contacts have no torsional friction to damp it. The gains place the poles at the
    PD's, roots of s² + kd s + kp, and the swing's at damping ``damping_ratio`` with its
    natural frequency ω (Ackermann's formula). K[0] is m kp, the PD's own stiffness.

    Raises:
        InvalidInput: a non-positive mass, inertia, length or gravity, or a damping ratio
            outside (0, 1].
    """
    values = {
        "mass_kg": mass_kg,
        "inertia_kgm2": inertia_kgm2,
        "length_m": length_m,
        "gravity_mps2": gravity_mps2,
    }
    for name, value in values.items():
        if not (np.isfinite(value) and value > 0.0):
            raise InvalidInput(f"{name} must be finite and > 0, got {value!r}")
    if not (0.0 < damping_ratio <= 1.0):
        raise InvalidInput(f"damping_ratio must be in (0, 1], got {damping_ratio!r}")
    m, inertia, length = float(mass_kg), float(inertia_kgm2), float(length_m)
    w2 = m * gravity_mps2 * length / inertia
    A = np.zeros((4, 4))
    A[0, 1] = A[2, 3] = 1.0
    A[3, 2] = -w2
    B = np.array([0.0, 1.0 / m, 0.0, length / inertia])
    # the closed loop's characteristic polynomial (s² + kd s + kp)(s² + 2ζω s + ω²)
    poly = np.polymul([1.0, kd, kp], [1.0, 2.0 * damping_ratio * np.sqrt(w2), w2])
    phi = sum(c * np.linalg.matrix_power(A, 4 - k) for k, c in enumerate(poly))
    ctrb = np.column_stack([B, A @ B, A @ A @ B, A @ A @ A @ B])
    return np.linalg.solve(ctrb.T, np.eye(4)[3]) @ phi
