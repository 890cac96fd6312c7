"""Motion primitives: smooth reference trajectories and the rotation decomposition of level 4.

* :class:`MinJerk`: a minimum-jerk segment between two points (fingertips or the object).
* :class:`PoseReference`: the object's reference pose over time (min-jerk in position and along
  the rotation's axis-angle), with velocity and acceleration.
* :class:`PivotReference`: the object turned about a fixed line (an edge on the table), then
  another reference.
* :func:`decompose_rotation`: a large rotation as a sequence of primitive rotations of at most
  90° about one axis each: flips about horizontal cube axes to bring the right face up, yaw
  steps about the vertical, and a final small tilt to the goal.
* :func:`regrasp_rotation`: a large rotation as two in-hand turns through one face-up
  intermediate orientation (the object is put down on the table there and grasped again),
  the intermediate chosen to make the larger of the two turns as small as possible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from wbc.errors import InvalidInput

__all__ = [
    "MinJerk",
    "PoseReference",
    "PivotReference",
    "pivoted",
    "ObjectReference",
    "Primitive",
    "decompose_rotation",
    "face_up_rotations",
    "level_rotation",
    "regrasp_rotation",
    "rotation_angles",
    "shortest_turn",
]


def _min_jerk(tau: float) -> tuple[float, float, float]:
    """s, ds/dτ, d²s/dτ² of the min-jerk profile at τ ∈ [0, 1] (clipped)."""
    if tau >= 1.0:
        return 1.0, 0.0, 0.0
    if tau <= 0.0:
        return 0.0, 0.0, 0.0
    t2 = tau * tau
    s = t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2)
    ds = 30.0 * t2 * (1.0 - tau) ** 2
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    return s, ds, dds


class MinJerk:
    """From ``start`` to ``end`` (arrays of any equal shape) in ``duration`` [s] from ``t0`` [s]."""

    def __init__(self, start: np.ndarray, end: np.ndarray, t0: float, duration: float):
        self.start = np.array(start, dtype=float)
        self.end = np.array(end, dtype=float)
        self.t0 = float(t0)
        self.duration = max(float(duration), 1e-3)

    @classmethod
    def with_speed(cls, start, end, t0: float, speed: float, minimum_s: float = 0.3) -> MinJerk:
        """Duration from the largest point distance at a mean speed [m/s] (at least minimum_s)."""
        d = np.asarray(end, dtype=float) - np.asarray(start, dtype=float)
        dist = float(np.max(np.linalg.norm(d.reshape(-1, d.shape[-1]), axis=-1)))
        return cls(start, end, t0, max(minimum_s, 1.875 * dist / speed))

    def done(self, t: float) -> bool:
        return t >= self.t0 + self.duration

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration at time t [s]."""
        s, ds, dds = _min_jerk((t - self.t0) / self.duration)
        delta = self.end - self.start
        return (
            self.start + s * delta,
            delta * ds / self.duration,
            delta * dds / self.duration**2,
        )


@dataclass
class ObjectReference:
    """The object reference at one instant (world frame)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    rotation: np.ndarray
    angular_velocity: np.ndarray


class PoseReference:
    """Object reference through position waypoints, min-jerk on each segment (at rest at each
    waypoint), and min-jerk along the rotation's axis-angle over the whole duration.

    Args:
        positions: (k, 3) waypoints [m], the first the start.
        rotation0, rotation1: start and end orientation (3, 3).
        t0: start time [s].
        speed: mean speed [m/s]; rotation_speed: mean angular speed [rad/s].
        turn_segment: if given, the index of the position segment during which the whole
            rotation happens (that segment lasts at least the rotation's time; typically a
            segment from a waypoint to itself: turn in place). Default: the rotation spans
            the whole reference from ``t0``.
    """

    def __init__(
        self, positions, rotation0, rotation1, t0, speed, rotation_speed, turn_segment=None
    ):
        self.points = np.atleast_2d(np.asarray(positions, dtype=float))
        self.r0, self.r1 = np.asarray(rotation0, float), np.asarray(rotation1, float)
        self.axis_angle = pin.log3(self.r0.T @ self.r1)  # in the start's axes
        self.t0 = float(t0)
        lengths = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        self.segment_s = np.maximum(0.5, 1.875 * lengths / speed)
        angle = float(np.linalg.norm(self.axis_angle))
        self.rotation_s = max(0.25, 1.875 * angle / rotation_speed)
        self.rotation_t0 = 0.0  # rotation start, after t0 [s]
        if turn_segment is not None:
            if not 0 <= int(turn_segment) < len(self.segment_s):
                raise InvalidInput(
                    f"turn_segment must be a segment index in [0, {len(self.segment_s) - 1}], "
                    f"got {turn_segment!r}"
                )
            k = int(turn_segment)
            self.segment_s[k] = max(self.segment_s[k], self.rotation_s)
            self.rotation_t0 = float(self.segment_s[:k].sum())
            self.rotation_s = float(self.segment_s[k])
        self.duration = max(float(self.segment_s.sum()), self.rotation_t0 + self.rotation_s, 0.25)

    def done(self, t: float) -> bool:
        return t >= self.t0 + self.duration

    def __call__(self, t: float) -> ObjectReference:
        tau = t - self.t0
        p, v, a = self.points[-1].copy(), np.zeros(3), np.zeros(3)
        start = 0.0
        for k, T in enumerate(self.segment_s):  # a few segments
            if tau < start + T:
                s, ds, dds = _min_jerk((tau - start) / T)
                d = self.points[k + 1] - self.points[k]
                p, v, a = self.points[k] + s * d, d * ds / T, d * dds / T**2
                break
            start += T
        s, ds, _ = _min_jerk((tau - self.rotation_t0) / self.rotation_s)
        rotation = self.r0 @ pin.exp3(s * self.axis_angle)
        omega = self.r0 @ self.axis_angle * (ds / self.rotation_s)
        return ObjectReference(p, v, a, rotation, omega)


def pivoted(point, axis, angle, position, rotation) -> tuple[np.ndarray, np.ndarray]:
    """The pose (position (3,) [m], rotation (3, 3)) of an object at ``position``,
    ``rotation`` turned by ``angle`` [rad] about the line through ``point`` [m] along the
    unit ``axis`` (world)."""
    turn = pin.exp3(np.asarray(axis, dtype=float) * float(angle))
    point = np.asarray(point, dtype=float)
    return point + turn @ (np.asarray(position, dtype=float) - point), turn @ rotation


class PivotReference:
    """The object turned about a fixed axis (an edge resting on the table), then ``then``.

    The object's centre goes along the arc about the line through ``point`` [m] along the
    unit ``axis`` (world) by ``angle`` [rad] from ``position0`` [m], its orientation from
    ``rotation0`` turned with it, min-jerk in the angle over ``duration`` [s] from ``t0``
    [s]; from ``t0 + duration`` on it is the reference ``then`` (which should start where
    the arc ends, at that time).

    Raises:
        InvalidInput: a zero axis, a non-finite angle or a duration not > 0.
    """

    def __init__(self, point, axis, angle, position0, rotation0, t0, duration, then):
        axis = np.asarray(axis, dtype=float)
        norm = float(np.linalg.norm(axis))
        if not norm > 1e-9:
            raise InvalidInput(f"axis must be a non-zero 3-vector, got {axis!r}")
        if not np.isfinite(angle):
            raise InvalidInput(f"angle must be finite [rad], got {angle!r}")
        if not duration > 0.0:
            raise InvalidInput(f"duration must be > 0 [s], got {duration!r}")
        self.point = np.asarray(point, dtype=float)
        self.axis = axis / norm
        self.angle = float(angle)
        self.arm = np.asarray(position0, dtype=float) - self.point
        self.r0 = np.asarray(rotation0, dtype=float)
        self.t0 = float(t0)
        self.pivot_s = float(duration)
        self.then = then
        self.duration = self.pivot_s + then.duration

    def done(self, t: float) -> bool:
        return t >= self.t0 + self.duration

    def __call__(self, t: float) -> ObjectReference:
        if t >= self.t0 + self.pivot_s:
            return self.then(t)
        s, ds, dds = _min_jerk((t - self.t0) / self.pivot_s)
        position, rotation = pivoted(
            self.point, self.axis, s * self.angle, self.point + self.arm, self.r0
        )
        arm = position - self.point
        w = self.axis * (self.angle * ds / self.pivot_s)  # angular velocity [rad/s]
        dw = self.axis * (self.angle * dds / self.pivot_s**2)
        velocity = np.cross(w, arm)
        acceleration = np.cross(dw, arm) + np.cross(w, velocity)
        return ObjectReference(position, velocity, acceleration, rotation, w)


@dataclass(frozen=True)
class Primitive:
    """One manipulation with one grasp: move the object to ``position`` [m], ``rotation``.

    ``axis`` is the world rotation axis (for the finger placement), or None. ``place`` means:
    put the object down on the table afterwards and let go (a re-grasp follows).
    """

    kind: str
    position: np.ndarray
    rotation: np.ndarray
    axis: np.ndarray | None
    place: bool


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    return pin.exp3(np.asarray(axis, dtype=float) * angle)


def decompose_rotation(
    rotation_start: np.ndarray,
    position_goal: np.ndarray,
    rotation_goal: np.ndarray,
    *,
    lift_height_m: float = 0.07,
    table_height_m: float = 0.0325,
    max_step_rad: float = np.pi / 2,
) -> list[Primitive]:
    """Primitive rotations from a face-up start to any goal orientation.

    1. Pose 2: the face-up orientation closest to the goal (minimal tilt of the goal).
    2. Flips: 90° rotations about a horizontal cube axis until the face that is up in pose 2
       is up (zero, one or two flips), each lifted to ``lift_height_m`` and put down again.
    3. Yaw: rotations about the vertical in steps of at most ``max_step_rad``, each on its
       own grasp (put down after each but the last).
    4. The last primitive goes to the goal pose itself (the remaining yaw step and the tilt).

    Args:
        rotation_start: (3, 3) the object's orientation now (a face up).
        position_goal: (3,) [m]; rotation_goal: (3, 3).
        lift_height_m: centre height for flips [m]; table_height_m: resting centre height [m].
        max_step_rad: largest rotation of one primitive [rad].
    """
    z = np.array([0.0, 0.0, 1.0])
    # pose 2: rotate the goal so that its local axis closest to vertical is vertical
    local_up = rotation_goal.T @ z
    k = int(np.argmax(np.abs(local_up)))
    axis_local = np.zeros(3)
    axis_local[k] = np.sign(local_up[k])
    up_world = rotation_goal @ axis_local
    tilt = np.cross(up_world, z)
    if np.linalg.norm(tilt) > 1e-9:
        angle = np.arccos(np.clip(up_world @ z, -1.0, 1.0))
        r2 = _rot(tilt / np.linalg.norm(tilt), angle) @ rotation_goal
    else:
        r2 = rotation_goal.copy()
    prims: list[Primitive] = []
    r = np.asarray(rotation_start, dtype=float).copy()
    for _ in range(2):  # flips
        current_up = r @ axis_local  # where the wanted up face's axis points now
        if current_up @ z > 0.9:
            break
        if current_up @ z < -0.9:  # upside down: flip about any horizontal cube axis
            cand = [r[:, j] for j in range(3) if abs(r[:, j] @ z) < 0.5]
            flip_axis = cand[0]
        else:
            flip_axis = np.cross(current_up, z)
            flip_axis /= np.linalg.norm(flip_axis)
        r = _rot(flip_axis, np.pi / 2) @ r
        # snap to the nearest face-up orientation (numerical drift)
        prims.append(Primitive("flip", np.zeros(3), r.copy(), flip_axis, True))
    # yaw from r to r2 (both face-up with the same face)
    yaw = pin.log3(r2 @ r.T)[2]
    n = max(1, int(np.ceil(abs(yaw) / max_step_rad - 1e-9)))
    for _ in range(n - 1):
        r = _rot(z, yaw / n) @ r
        prims.append(Primitive("yaw", np.zeros(3), r.copy(), z, True))
    prims.append(Primitive("goal", np.asarray(position_goal, float), rotation_goal, None, False))
    # positions: flips and yaws happen in place, lifted
    out = []
    for p in prims:
        if p.kind == "goal":
            out.append(p)
        else:
            out.append(
                Primitive(
                    p.kind, np.array([np.nan, np.nan, lift_height_m]), p.rotation, p.axis, p.place
                )
            )
    del table_height_m
    return out


def rotation_angles(rotation: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """Angles [rad] of the rotations from ``rotation`` (3, 3) to each of ``rotations`` (n, 3, 3)."""
    traces = np.einsum("ij,nij->n", np.asarray(rotation, dtype=float), rotations)
    return np.arccos(np.clip(0.5 * (traces - 1.0), -1.0, 1.0))


def shortest_turn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) that takes the unit vector ``a`` (3,) to the unit vector
    ``b`` (3,) (about ``a × b``); the identity if they are parallel (or opposite)."""
    axis = np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )
    s = float(np.linalg.norm(axis))
    if s < 1e-12:
        return np.eye(3)
    return pin.exp3(axis / s * float(np.arctan2(s, float(a @ b))))


def level_rotation(rotation: np.ndarray) -> np.ndarray:
    """The face-up orientation (3, 3) nearest to ``rotation``: its most vertical axis turned
    onto the world z axis by the smallest rotation."""
    k = int(np.argmax(np.abs(rotation[2])))
    axis = rotation[:, k] * np.sign(rotation[2, k])
    return shortest_turn(axis, np.array([0.0, 0.0, 1.0])) @ rotation


def face_up_rotations(n_yaw: int = 72) -> np.ndarray:
    """The orientations (6·n_yaw, 3, 3) that rest on a face: each of the 6 faces up, at
    ``n_yaw`` yaw angles evenly spaced over a full turn."""
    z = np.array([0.0, 0.0, 1.0])
    bases = []
    for k in range(3):
        for sign in (1.0, -1.0):
            up = np.zeros(3)
            up[k] = sign  # this object axis points up
            axis = np.cross(up, z)
            if np.linalg.norm(axis) < 1e-9:
                bases.append(np.eye(3) if sign > 0 else _rot([1.0, 0.0, 0.0], np.pi))
            else:
                bases.append(_rot(axis / np.linalg.norm(axis), np.pi / 2))
    yaws = np.stack([_rot(z, a) for a in np.linspace(0.0, 2.0 * np.pi, n_yaw, endpoint=False)])
    return np.einsum("yij,bjk->byik", yaws, np.stack(bases)).reshape(-1, 3, 3)


def regrasp_rotation(
    rotation_start: np.ndarray,
    rotation_goal: np.ndarray,
    *,
    max_turn_rad: float = 1.75,
    n_yaw: int = 72,
) -> tuple[np.ndarray | None, float, float]:
    """The face-up intermediate orientation of a two-turn rotation.

    If the direct turn is at most ``max_turn_rad``, no intermediate is needed. Otherwise the
    intermediate minimises the larger of the two turns (start → intermediate in one grasp,
    put down, intermediate → goal in the next; ties broken by their sum).

    Args:
        rotation_start: (3, 3) the object's orientation now.
        rotation_goal: (3, 3) the goal orientation.
        max_turn_rad: the largest turn of one grasp [rad].
        n_yaw: yaw samples of the face-up orientations (:func:`face_up_rotations`).

    Returns:
        (intermediate (3, 3) or None, first turn [rad], second turn [rad]).
    """
    start = np.asarray(rotation_start, dtype=float)
    goal = np.asarray(rotation_goal, dtype=float)
    direct = float(rotation_angles(start, goal[None])[0])
    if direct <= max_turn_rad:
        return None, direct, 0.0
    mids = face_up_rotations(n_yaw)
    first = rotation_angles(start, mids)
    second = rotation_angles(goal, mids)
    k = int(np.argmin(np.maximum(first, second) + 1e-3 * (first + second)))
    return mids[k], float(first[k]), float(second[k])
