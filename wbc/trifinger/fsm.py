"""The TriFinger state machine: Reset → Align → Lower → Into → Goal (→ Place → Reset ...).

* **Reset**: fingers up to their home positions, well above the object; contacts off.
* **Align**: choose the grasp (:func:`~wbc.trifinger.grasp.plan_grasp`), fingertips to points
  above and outside the contact points.
* **Lower**: down to the contact height, still outside the faces.
* **Into**: contacts on (force variables with friction cones and a minimum normal force, or the
  constant inward force of the baseline); the tips press towards the object centre until the
  fingertip sensors of every finger in contact trip (force closure).
* **Goal**: the object follows a reference from its pose to the primitive's goal pose.
* **Place** (between the primitives of a rotation decomposition): the object goes down to the
  table, the fingers let go, and the machine starts over at Reset for the next primitive.
* **Rest** (the cuboid at levels 1-3, a goal on the table, :attr:`TriFingerSystem.set_down`):
  hung over its goal with an edge on the table, it was set down (Place) and let go; the
  fingers go home and stay there until the camera sees it off the goal (then Reset).

Level 4 (``rotation_strategy``): ``"regrasp"`` (the default) turns the object in one grasp
along the geodesic when that turn is at most ``max_in_hand_rad``; a larger rotation goes through
one face-up intermediate orientation (:func:`~wbc.trifinger.primitives.regrasp_rotation`): a
first grasp lifts the object just clear of the table, turns it there, puts it down (Place) and
lets go; the second grasp carries it to the goal pose (each turn at most ~100°). ``"direct"``
is one grasp only, turning by at most ``max_in_hand_rad``. ``"decompose"`` runs the primitive
rotations of :func:`~wbc.trifinger.primitives.decompose_rotation` (flips about a horizontal
axis held by the two fingers on the faces it passes through, let go as soon as the turn is
within 0.1 rad; yaw steps put down with Place), re-grasping in between; in the MuJoCo plant
the flips overshoot (the object turns ahead of its reference on the two-finger hinge) and the
cube often tumbles when let go.

Level 4 placement checks reachability (:class:`~wbc.trifinger.reach.FingerReach`: IK of each
finger from its configuration, the lower link clear of the object): a finger that cannot reach
its contact or pre-grasp point costs the placement 100, and so does, for the cube's goal
primitive, one that cannot reach its contact with the cube at the goal pose (the cube there
the obstacle: :attr:`TriFingerSystem.cube_goal_reach`); if no three-finger placement is
reachable where the cube lies (at the arena edge), two fingers on opposite faces first slide
it along the table to the arena centre ("centre" primitive); a regrasp turned where the cube
lies takes a face-up intermediate whose turn-aware grasp is reachable and has no finger on a
face turning down.

The cuboid at levels 1-3 (two fingers on its long faces): the placement is checked for reach
where it lies (each finger at its contact and pressed _PRESS_CHECK_M into the face:
:attr:`TriFingerSystem.press_check`) and, with the contacts moved with it, at the goal (no
finger on a face turned away from it); if no pair of fingers reaches both, it is first carried to an intermediate
point on the table (within 8 cm of the centre, least detour first) that a pair reaches from
here, 2 cm past it too, and from which a pair reaches the goal; put down there, grasped again.
If no point works with the cuboid turned as it is, it is turned about the vertical (30-90 deg,
smallest first) on that carry: levels 1-3 leave its orientation free. If no pair reaches its
long faces where it lies (at the arena's edge a finger would reach round to the far face), two
fingers on its end faces first slide it along the table to such a point (the ``"centre"``
primitive, :attr:`TriFingerSystem.cuboid_slide`); put down there, grasped by its long faces.

The cuboid at level 4 (everything gated on ``cuboid_l4``; the geometry in
:mod:`wbc.trifinger.hinge`): two fingers hang it from a hinge that leaves it in the goal
orientation and carry it to the goal; if no hinge is reachable where it lies, a regrasp first
rolls it onto another long face and / or turns it about the vertical (put down 2 mm above the
table; a roll that hangs 47.5 deg or more short of its face, with the ``roll_tip``, is turned
about its lowest long edge onto that face first, or it would fall back); if no roll helps, a
hinge with up to 80 deg of swing; else it is carried to the goal at the best yaw. With the
``pivot`` (the default) a hinge may swing it up to 95 deg: one that
swings it more than 40 deg is first stood up about its bottom edge on the far side from the
line (that edge stays on the table, :class:`~wbc.trifinger.primitives.PivotReference`) until
it hangs at rest from the line, and lifted from there. A hinge or roll whose fingertips would
roll more than 10 mm past a face's edge as the line through them turns in the hand (the tips'
frames from the fingers' IK at both ends, :func:`~wbc.trifinger.hinge.rolling_shifts`) is
passed over, and a roll whose goal hinges all would is taken last; if every one would, the
first after all; a hinge or roll grasp that failed is not planned again. The goal hinge's
contacts are moved against their predicted rolling (:attr:`TriFingerSystem.roll_compensation`,
:func:`~wbc.trifinger.hinge.compensated_contacts`), so that they roll to the planned places,
opposite each other (by a part of the prediction if all of it would take a tip nearer the
table). Hung at the goal, the reference over, its swing about the hinge line is damped (not
while a nudge is on a face). Held at the goal
more than 0.1 rad off about the hinge line, the resting finger nudges it: with
``three_finger_hold`` (the default) and the cuboid less than ``join_max_error_rad`` (45 deg)
off its goal orientation it presses into a face until its sensor feels it, and its contact
then joins the grasp QP (:meth:`TriFingerController.add_finger`), which then controls the
orientation about the line too, to the end of the episode; further off, it pushes as a stop.

Timeouts of every state, a dropped object (the fingertip sensors lose the object for
``drop_time_s``) or a lost grasp go back to Reset, which re-plans from the object's pose; so
does, for the cuboid, a QP with no solution (any tick in Into, _FALLBACK_TICKS in a row while
it is held), and at level 4 a three-finger grasp whose QP only the regularised retry has solved
for ``joined_retry_limit_s``.
"""

from __future__ import annotations

from dataclasses import replace
from numbers import Real

import numpy as np
import pinocchio as pin

from wbc.control import PD
from wbc.errors import InvalidInput
from wbc.fsm import State, StateMachine
from wbc.models.trifinger import HOME_CONFIGURATION

from .benchmark import Pose
from .controller import GRAVITY_MPS2, Gains, GraspMode, TriFingerController
from .estimator import ObjectEstimator
from .grasp import (
    GraspPlan,
    finger_directions,
    is_elongated,
    plan_grasp,
    plan_hinge_grasp,
)
from .hinge import (
    HINGE_LAST_SWING_RAD,
    HINGE_MAX_SWING_RAD,
    MAX_ROLLS,
    NUDGE_CLEARANCE_M,
    NUDGE_RAD,
    NUDGES,
    PIVOT_MAX_SWING_RAD,
    ROLL_HEIGHT_M,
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
from .primitives import (
    MinJerk,
    PivotReference,
    PoseReference,
    Primitive,
    decompose_rotation,
    face_up_rotations,
    level_rotation,
    pivoted,
    regrasp_rotation,
    rotation_angles,
)
from .reach import FingerReach

__all__ = ["TriFingerSystem", "STATES", "ROTATION_STRATEGIES"]

STATES = ("reset", "align", "lower", "into", "goal", "place", "rest")
#: level 4: "regrasp" (one or two in-hand turns through a face-up intermediate, put down in
#: between, :func:`regrasp_rotation`), "direct" (one grasp, at most max_in_hand_rad along the
#: geodesic) or "decompose" (flips and yaw steps of at most 90 deg with re-grasps,
#: :func:`decompose_rotation`)
ROTATION_STRATEGIES = ("regrasp", "direct", "decompose")
_CLEARANCE_M = 0.025  # pre-grasp distance of the tip surface from the face [m]
_ABOVE_M = 0.03  # height of the align points above the object's top [m]
_PRESS_M = 0.02  # how far inside the face the Into targets go at most [m]
_PRESS_SPEED_MPS = 0.02  # speed of the Into targets into the faces [m/s]
_PRESS_CHECK_M = 0.005  # :attr:`TriFingerSystem.press_check`: the pressed tip this far in [m]
_LOST_M = 0.03  # camera object this far from the fingertips' centre: lost [m]
_LIFT_M = 0.015  # the object travels this much above the higher of start and goal [m]
_RETREAT_M = 0.03  # Reset from a grasp: the tips first move this far off the faces [m]
_FLIP_CLEARANCE_M = 0.006  # the turning edges of a flip clear the table by this [m]
_TURN_DONE_RAD = 0.1  # a placed primitive's orientation reached within this angle [rad]
_REGRASP_DONE_RAD = 0.1  # a regrasp turn is put down once within this angle [rad] (Place levels it)
_REGRASP_WAIT_S = 0.3  # level 4: ... or this long after its reference ended [s]
_TURN_CLEARANCE_M = 0.008  # a regrasp turn: the object's corners clear the table by this [m]
_TURN_HEIGHT_M = 0.07  # level 4: centre height of the object during a central turn [m]
_CENTRAL_TURN_MIN_RAD = 0.3  # level 4: smaller turns happen on the way to the goal [rad]
_CARRY_COS = 0.2  # level 4: a grasp face turned further from its finger: carry it first [-]
_CARRY_M = 0.04  # level 4: ... unless the object is this close to the turn point [m]
_AT_CENTRE_M = 0.005  # level 4: the object is this close to the turn point: turn in place [m]
_CARRY_DONE_M = 0.005  # level 4: a carry ends within this of its position [m]
_SLIDE_PRESS_M = 0.003  # level 4 centring slide: the centre target this far down [m]
_RESET_SETTLE_L4_S = 0.1  # level 4: Reset ends this long after it started at the earliest [s]
_PLACE_PRESS_M = 0.004  # level 4 Place: the centre target this far below resting height [m]
_REST_TOL_M = 0.0015  # level 4 Place: resting = centre within this of its resting height [m]
_REST_WAIT_S = 0.8  # level 4 Place: let go this long after the reference at the latest [s]
_REST_TILT_RAD = np.radians(1.0)  # level 4 Place: resting = tilt below this [rad]
_VIA_RADIUS_M = 0.08  # cuboid: carry-first intermediate points within this of the centre [m]
_VIA_STEP_M = 0.02  # cuboid: ... on a grid of this spacing [m]
_VIA_TRIES = 25  # cuboid: at most this many intermediate points checked (least detour first)
_VIA_MARGIN_M = 0.02  # cuboid: the contacts reachable this much beyond the move's end too [m]
_FACING_COS = 0.0  # cuboid: a face turned further from a finger is out of its reach [-]
_ROLL_CARRY_MIN_M = 0.08  # cuboid L4: a goal this far off: roll it over there [m]
_PIVOT_MIN_RAD = float(np.radians(40.0))  # cuboid L4: a hinge swinging it more: pivot [rad]
_PIVOT_REST_M = 0.003  # cuboid L4: ... if its centre is this close to resting height [m]
_PIVOT_RATE_RADPS = 1.0  # cuboid L4: the pivot's mean rate [rad/s]
#: cuboid L4 (TriFingerSystem.roll_tip): a roll put down hanging between these angles short
#: of (or past) its set-down orientation about its long axis is tipped over its lowest long
#: edge onto the face it should come to [rad]. Let go from 49-73 deg short (fresh goals 305,
#: 312, 323, 332) it fell back onto the face it lay on; from up to 46 deg it fell forward
_ROLL_TIP_RAD = float(np.radians(47.5))
_ROLL_TIP_MAX_RAD = float(np.radians(100.0))
#: ... about an edge no corner goes more than this below (the long axis may tilt a little) [m]
_ROLL_TIP_SINK_M = 0.003
#: ... pressed this far into the table (its friction holds the edge: carried as it hangs,
#: the edge has no load, and L4 goal 332's slid 14 mm along the table instead of turning) [m]
_ROLL_TIP_PRESS_M = 0.004
#: cuboid L4 (TriFingerSystem.endgame_s): a placed primitive (a roll, a carry) under way
#: less than this before the episode's end is not put down: there is no time left for the
#: regrasp and the goal hinge after it (Place, Reset, Align, Lower, Into and a goal hinge's
#: reference take ~6 s), and the cost counts the pose at the end [s]
_ENDGAME_S = 4.5
#: the signs of a box's eight corners in its frame
_CORNER_SIGNS = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])
_SAME_PLAN_M = 0.003  # cuboid L4: contacts this close (object frame): the same grasp [m]
# cuboid L4 (TriFingerSystem.roll_compensation_shares): the shares of the predicted rolling
# tried, largest first, until the moved tips keep clear of the table. All or nothing, fresh
# goals 300-339 / 340-379 / 500-539 0.1527 / 0.0999 / 0.1768; with the smaller shares (and
# failures remembered by the plan before compensation) 0.1401 / 0.0954 / 0.1715
_COMPENSATION_SHARES = (1.0, 0.75, 0.5, 0.25)
# cuboid L4: a nudging fingertip pressing into its face joins the grasp once its sensor
# feels this share of the touch threshold (a free tip's position task pushes weakly: 20 mm
# into the face, L4 goal 9's tip felt 0.04 N)
_JOIN_TOUCH_SHARE = 0.2
_JOIN_MAX_ERROR_RAD = float(np.radians(45.0))  # see TriFingerSystem.join_max_error_rad
_FALLBACK_TICKS = 10  # cuboid: this many fallback ticks in a row while held: back to Reset
#: cuboid L4, three fingers holding: this long [s] of ticks in a row that only the retry
#: solved: back to Reset. On the training goals (40-59) the runs of retried ticks were 11
#: to 76 ticks long and then failed, except goal 59: every tick from its join at 7.26 s to
#: the end (7739), ending at 0.062, where a Reset at the join had ended at 0.0135. Goal 59
#: with 1.0 s: 0.0397, with 0.3 s: 0.0326. On the 60 goals (evaluation / held-out /
#: training) 0.0670 / 0.1947 / 0.1749 against 0.0670 / 0.1947 / 0.1764 with no limit:
#: only goal 59 changed
_RETRY_RUN_S = 0.3
#: cuboid (:attr:`TriFingerSystem.limit_check`): a placement's posture with a joint this
#: close to a position limit is out of reach [rad]
_LIMIT_MARGIN_RAD = 0.05
_VIA_DONE_M = 0.02  # cuboid: the object this close to the last intermediate: no second carry [m]
#: cuboid, levels 1-3: if no intermediate point works with the cuboid turned as it is, these
#: turns about the vertical on the carry there are tried, smallest first [rad]
_VIA_YAWS_RAD = np.radians([30.0, -30.0, 60.0, -60.0, 90.0, -90.0])
_MAX_SLIDES = 2  # cuboid, levels 1-3: at most this many end-face slides planned [-]
# cuboid, levels 1-3, a goal on the table (its centre within _ON_TABLE_M of resting height):
# hung above it (centre _SET_DOWN_Z_M or more up) within _SET_DOWN_XY_M of the goal for
# _SET_DOWN_WAIT_S once the reference is there: set down and let go; resting there, the
# fingers stay home until the camera sees it more than _REST_OFF_M off the goal for
# _REST_OFF_S (the noisy camera's filtered estimate of a resting object wanders ~1-2 mm)
_ON_TABLE_M = 0.001  # [m]
_SET_DOWN_XY_M = 0.0025  # [m]
_SET_DOWN_Z_M = 0.0004  # [m]
_SET_DOWN_WAIT_S = 0.3  # [s]
_REST_OFF_M = 0.003  # [m]
_REST_OFF_S = 0.5  # [s]
# cuboid, levels 1-3 (:attr:`TriFingerSystem.stuck_retry`): its reference done, the object more
# than _STUCK_M from the goal and not _STUCK_PROGRESS_M nearer for _STUCK_S: back to Reset
_STUCK_M = 0.005  # [m]
_STUCK_PROGRESS_M = 0.001  # [m]
_STUCK_S = 1.0  # [s]


class _Sustained:
    """True once a condition has held for ``seconds`` [s] without a break."""

    def __init__(self, seconds: float):
        self.seconds = float(seconds)
        self.since: float | None = None

    def reset(self) -> None:
        self.since = None

    def __call__(self, t: float, condition: bool) -> bool:
        if not condition:
            self.since = None
            return False
        if self.since is None:
            self.since = t
        return t - self.since >= self.seconds


class _NoProgress:
    """True once a distance above ``floor_m`` [m] has not come ``progress_m`` [m] below its
    value at the start of the window for ``seconds`` [s] (each such drop starts the window
    again; a distance at or below ``floor_m`` ends it)."""

    def __init__(self, floor_m: float, progress_m: float, seconds: float):
        self.floor_m = float(floor_m)
        self.progress_m = float(progress_m)
        self.seconds = float(seconds)
        self.since: float | None = None
        self.start_m = np.inf

    def reset(self) -> None:
        self.since, self.start_m = None, np.inf

    def __call__(self, t: float, distance_m: float) -> bool:
        if distance_m <= self.floor_m:
            self.reset()
            return False
        if self.since is None or distance_m < self.start_m - self.progress_m:
            self.since, self.start_m = t, distance_m
        return t - self.since >= self.seconds


def _positive_or_none(value, name: str, what: str, unit: str) -> float | None:
    """``value`` as a float if it is a finite real number > 0, None if None.

    Raises:
        InvalidInput: anything else (naming ``name``, ``what`` it must be and its ``unit``).
    """
    if value is None:
        return None
    number = isinstance(value, Real) and not isinstance(value, bool)
    if not (number and np.isfinite(value) and value > 0):
        raise InvalidInput(f"{name} must be a finite {what} > 0 [{unit}] or None, got {value!r}")
    return float(value)


class _PositiveOrNone:
    """A settings attribute that holds a finite real number > 0 as a float, or None; a bad
    value raises :class:`InvalidInput` naming the attribute, ``what`` it must be and its
    ``unit`` (:func:`_positive_or_none`), and leaves the value as it was."""

    def __init__(self, what: str, unit: str, doc: str):
        self.what, self.unit, self.__doc__ = what, unit, doc

    def __set_name__(self, owner, name: str) -> None:
        self.name, self.slot = name, f"_{name}"

    def __get__(self, obj, owner=None):
        return self if obj is None else getattr(obj, self.slot)

    def __set__(self, obj, value) -> None:
        setattr(obj, self.slot, _positive_or_none(value, self.name, self.what, self.unit))


def _via_points(start: np.ndarray, goal: np.ndarray) -> list[np.ndarray]:
    """Cuboid: the intermediate points [m] to try on the way from ``start`` to ``goal`` (the
    grid of _VIA_STEP_M within _VIA_RADIUS_M of the arena centre, at the height of ``start``),
    least detour first (nearer the centre on ties), at most _VIA_TRIES."""
    g = np.arange(-_VIA_RADIUS_M, _VIA_RADIUS_M + 1e-9, _VIA_STEP_M)
    xy = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    xy = xy[np.linalg.norm(xy, axis=1) <= _VIA_RADIUS_M + 1e-9]
    detour = np.linalg.norm(xy - start[:2], axis=1) + np.linalg.norm(xy - goal[:2], axis=1)
    order = np.argsort(detour + 1e-3 * np.linalg.norm(xy, axis=1))[:_VIA_TRIES]
    return [np.r_[xy[k], start[2]] for k in order]


def _quat_to_rotation(q: np.ndarray) -> np.ndarray:
    return pin.Quaternion(q[0], q[1], q[2], q[3]).normalized().toRotationMatrix()


class TriFingerSystem:
    """Controller + estimator + state machine for one episode.

    Args:
        scene: the TriFinger scene.
        goal: the goal pose.
        level: benchmark level (level 4 uses the rotation decomposition).
        mode: :class:`GraspMode`.
        gains: controller gains (default :class:`Gains`, at level 4 :meth:`Gains.level4`).
        filter_gain: the estimator's camera filter gain (1 for an ideal camera).
        drop_time_s: lost contact for this long in Goal = a dropped object [s].
    """

    def __init__(
        self,
        scene,
        goal: Pose,
        level: int,
        mode: GraspMode = GraspMode.QP,
        gains=None,
        *,
        filter_gain: float = 1.0,
        drop_time_s: float = 0.2,
        dt: float = 0.001,
        rotation_strategy: str = "regrasp",
        max_in_hand_rad: float = 1.8,
    ):
        if rotation_strategy not in ROTATION_STRATEGIES:
            raise InvalidInput(
                f"unknown rotation_strategy {rotation_strategy!r}; valid: {ROTATION_STRATEGIES}"
            )
        self.rotation_strategy = rotation_strategy
        self.max_in_hand_rad = float(max_in_hand_rad)
        self.scene = scene
        self.level = int(level)
        self.goal = goal
        self.goal_rotation = _quat_to_rotation(goal.quaternion)
        half = 0.5 * np.array(scene.params[f"{scene.objects['object']}_size_m"])
        elongated = is_elongated(half)
        #: the cuboid at level 4: two fingers hang it from a hinge that leaves it in the goal
        #: orientation (:meth:`_cuboid_hinge`), else carry it there at the best yaw
        self.cuboid_l4 = elongated and self.level == 4
        if gains is None:
            gains = Gains.defaults(self.level, elongated)
        self.ctrl = TriFingerController(scene, mode, gains, dt=dt)
        # two point contacts cannot put a moment on the object about the line through them:
        # the cuboid's orientation command drops it at every level. Commanded, it set the
        # held cuboid swinging (level 2 goal 3: held within 0.8 mm at 4.5 s, then a growing
        # ~3 Hz oscillation, up to 160 deg/s, until the QP failed at 12.9 s and it dropped:
        # cost 0.449; dropped: 0.0019, within 0.8 mm to the end)
        self.ctrl.hinge_free = elongated
        self.gains = self.ctrl.gains
        # the cuboid's two-finger grasp at levels 1-3: its orientation follows the line through
        # the tips. Not at level 4, whose hinges and nudges steer the turn about that line and
        # need to see it, which a delayed camera does not give (level 4 is measured with the
        # ideal camera, which the line frame would follow to rounding: left as it was)
        self.estimator = ObjectEstimator(filter_gain, line_frame=elongated and self.level != 4)
        self.drop_time_s = float(drop_time_s)
        self.release_flips = True
        #: level 4 regrasp: choose the grasp faces for the start and the end of each turn
        self.turn_aware_grasp = True
        #: level 4 regrasp: turns larger than _CENTRAL_TURN_MIN_RAD are made at turn_point_m
        #: (the object is carried there, turned in place, then carried to the goal)
        self.central_turn = not elongated
        #: Into also closes on a weak touch (every finger over 0.3 x the threshold, at the end of
        #: its press): at level 4, and for the cube at every level. The cube ~135 mm from the
        #: arena centre (held-out L1 goal 23, L2 goal 24) reads 0.03-0.11 N there and timed out
        #: in Into until the episode ended (0.138, 0.426; now 0.0000 each). The cuboid at levels
        #: 1-3 is not measured with it
        self.weak_touch = self.level == 4 or not elongated
        self.turn_point_m = (0.0, 0.0, _TURN_HEIGHT_M)
        self._into_failures = 0
        self._in_into = False
        model = scene.robot.model
        self._model, self._data = model, model.createData()
        self._tip_ids = [scene.robot.frame_id(f) for f in self.ctrl.frames]
        pin.framesForwardKinematics(model, self._data, HOME_CONFIGURATION)
        self.home_tips = np.array([self._data.oMf[f].translation.copy() for f in self._tip_ids])
        self.tips = self.home_tips.copy()
        #: level 4: fingertip reachability (IK from the current configuration) in the placement
        self.reach_check = True
        #: the reach check also rejects a posture whose tip capsule would meet the object
        #: with its side (goal 75's second Into pressed the cuboid's top edge with finger 0's
        #: shaft for 2 s, outside the old 12 mm sensor sphere). Off: with the touch sensor on
        #: the whole tip capsule (models/trifinger.py) it changed the cuboid's level 4 on the
        #: fresh goals 60-99 by +0.0005 +- 0.017 (0.1685 -> 0.1689; benchmarks/README.md)
        self.shaft_check = False
        #: the cuboid's goal hinge at level 4: its fingers' postures at the goal pose are
        #: also checked for the torque that holds it there (:data:`~wbc.trifinger.reach.
        #: HOLD_TORQUE_SHARE` of the effort limits, the squeeze and half its weight at each
        #: tip; goals 68 / 83 spent 28 / 34 % of their goal ticks with a holding joint at
        #: its limit, and sagged or swung off). Off: on the fresh goals 100-139 it changed
        #: 3 of 40 plans and the mean by -0.0005 +- 0.004 (the saturation comes on the move,
        #: with normal forces up to 1.3 N, not in the static hold it checks)
        self.hold_check = False
        self._finger_reach = FingerReach(model, self._tip_ids, tip_radius_m=self.ctrl.tip_radius)
        self._q = HOME_CONFIGURATION.copy()
        self._reach_now = None
        #: an elongated object (the cuboid, two-finger grasp) at levels 1-3: the placement is
        #: checked for reach where it lies and at the goal; if no pair of fingers reaches
        #: both, it is carried to a reachable intermediate point first (:meth:`_cuboid_via`)
        self.cuboid_reach = elongated and self.level != 4
        #: the cube at level 4: the placement of the goal primitive is checked for reach at
        #: the goal pose as well (the contacts moved with the cube to the goal in the
        #: primitive's orientation, the cube there the obstacle), not only where it lies.
        #: Held-out goal 30: fingers 0 and 2 planned where their lower links ran into the cube
        #: at the goal, which it then stopped 40-47 mm short of (0.183; with it 0.010). Goals
        #: 0-19 0.0150 -> 0.0150 (every goal within 3e-4), held-out 20-39 0.0816 -> 0.0407,
        #: fresh 40-79 0.0319 -> 0.0165 (paired -0.015 +- 0.015). Not adopted on top of it: a
        #: finger out of reach only at the goal costing 50 instead of 100 (20-39 0.0407 ->
        #: 0.0513, 50-59 0.0301 -> 0.0235); a Reset once a held finger read < 0.03 N for 0.5 s
        #: (20-29 0.0181 -> 0.0585, 50-59 0.0301 -> 0.0413: it fired in grasps that held)
        self.cube_goal_reach = self.level == 4 and not elongated
        self._last_via: np.ndarray | None = None
        #: the cuboid at levels 1-3 where no pair of fingers reaches its long faces (at the
        #: arena's edge) and no carry helps: two fingers on its end faces first slide it
        #: along the table to an intermediate point from which a pair reaches the long faces
        #: there and at the goal (:meth:`_cuboid_slide_via`, the "centre" primitive)
        self.cuboid_slide = True
        self._slides = 0
        #: the cuboid at levels 1-3, a goal on the table: hung from the two-finger hinge a few
        #: degrees tilted with an edge on the table (its centre 0.5-2 mm up, a cost of
        #: 0.003-0.01 at level 1), it is set down there and let go (state ``"rest"``: the
        #: fingers home, back to Reset if it is seen off the goal)
        self.set_down = True
        self._goal_on_table = False
        self._setting_down = False
        self._hung = _Sustained(_SET_DOWN_WAIT_S)
        self._off = _Sustained(_REST_OFF_S)
        #: the cuboid at levels 1-3: held with its reference done but stuck off the goal (a
        #: finger at a joint or torque limit; Goal has no timeout), back to Reset and grasped
        #: again from where it is (_STUCK_M, _STUCK_PROGRESS_M, _STUCK_S). Off: at 5 mm L1
        #: goals 65 / 46 / 198 0.063 / 0.065 / 0.059 -> 0.001 / 0.024 / 0.0003, but 130 0.027
        #: -> 0.049 and L2 181 0.0007 -> 0.0062 (a slow approach cut short); at 10 mm it
        #: fired on none of the fresh goals 200-239 (L1-3 unchanged)
        self.stuck_retry = False
        self._stuck = _NoProgress(_STUCK_M, _STUCK_PROGRESS_M, _STUCK_S)
        #: the cuboid at levels 1-3: a finger that reaches its contact but cannot press
        #: _PRESS_CHECK_M into the face is out of its reach (L3 goal 139: finger 0 came 1 mm
        #: short of its contact and 6 mm short 3 mm in, a joint at its limit; Into timed out
        #: four times on that grasp to the end of the episode, 0.45; now 0.0015). On the
        #: fresh goals 160-199 it changes no episode (L1-3 0.0042 / 0.0007 / 0.0010)
        self.press_check = self.cuboid_reach
        #: cuboid, levels 1-3: the turn about the vertical [rad] of the carry to ``_last_via``
        self._via_yaw = 0.0
        self._hinge_plan: GraspPlan | None = None
        #: the cuboid at level 4: ``_hinge_plan`` before the roll compensation (a failed
        #: one is remembered by it in ``_failed_plans``)
        self._hinge_planned: GraspPlan | None = None
        self._rolls = 0
        #: the cuboid at level 4, hung at the goal: the resting finger nudges it about the
        #: hinge line towards the goal orientation (:meth:`_nudge`)
        self.nudge = True
        self.episode_end_s = None  # see the property
        # the cuboid at level 4 with episode_end_s known (see the property endgame_s).
        # Fresh goals 737 / 773 put
        # a roll down at 12.3 / 12.9 s and ended on the table at 0.514 / 0.518; held:
        # 0.273 / 0.296. Screens 300-339 / 340-379 0.0996 / 0.0972 -> 0.0909 / 0.0972, and
        # on the fresh goals 860-899 / 900-939 (the rule set before the run: its mean below
        # HEAD's) 0.0818 / 0.0907 -> 0.0800 / 0.0849; every goal it changed there improved
        # (the hold only once the primitive ended). The hold at once, also for a primitive
        # under way: screens 0.0909 / 0.0972 -> 0.0906 / 0.0947, confirmation 940-979 /
        # 980-1019 0.1294 / 0.1103 -> 0.1297 / 0.1083 (5 goals better, 2 worse)
        self.endgame_s = _ENDGAME_S
        #: the cuboid at level 4: no hinge or roll whose contacts roll off their faces
        #: (:meth:`_rolls_off`)
        self.rolling_check = True
        #: the cuboid at level 4, a roll put down hanging more than _ROLL_TIP_RAD short of
        #: its set-down orientation about its long axis (the fingertips rolled or slid on its
        #: end faces as it came off the table): once lowered to the table it is turned about
        #: its lowest long edge, which rests there, onto the face it should come to
        #: (:meth:`_roll_tip`), instead of let go to fall back onto the face it lay on.
        #: With the edge at the table's top: screens 300-339 / 340-379 0.0906 / 0.0947 ->
        #: 0.0841 / 0.0970, confirmation (a rule set before the runs) 1020-1059 / 1060-1099
        #: 0.1511 / 0.1202 -> 0.1467 / 0.1202; four of its eight tips there landed on their
        #: face, and on goal 332 the edge slid 14 mm along the table instead of turning (the
        #: grasp carries all the weight, so the edge had no load for its friction; carrying
        #: 20 % or 60 % of it, goals 305 / 312 fell back). With the edge pressed
        #: _ROLL_TIP_PRESS_M into the table all eight landed, screens -> 0.0767 / 0.0914,
        #: confirmation 1100-1139 / 1140-1179 0.1043 / 0.0961 -> 0.1043 / 0.0960 (one goal
        #: changed: few rolls there hang that far short)
        self.roll_tip = True
        #: the cuboid at level 4, a goal hinge: its contacts moved against their predicted
        #: rolling (:meth:`_compensated`), so that they arrive opposite each other where the
        #: hinge offset hangs it in the goal orientation (contacts that are not opposite put
        #: the two-contact grasp's forces on the friction cone; fresh goal 226, whose plan
        #: is not compensated, ends 64 deg off that way). Measured on fresh goals at 469a262
        #: (session 30): 300-339 / 340-379 0.1612 / 0.1249 -> 0.1527 / 0.0999, and on 380-419,
        #: by a rule set before that run (its mean must go down), 0.1726 -> 0.1580 (success
        #: 25 -> 38 %). It had been off since an early version, on the 20 evaluation goals:
        #: mean 0.0702 -> 0.0859 there (goals 3 / 4 / 7 0.028 / 0.045 / 0.117 -> 0.012 /
        #: 0.021 / 0.027, but 0 / 6 / 18 0.008 / 0.014 / 0.051 -> 0.027 / 0.026 / 0.087 and
        #: goal 2, after drops, 0.060 -> 0.43); compensating only predicted rolls <= 8 mm: 0.0898
        self.roll_compensation = True
        self.roll_compensation_shares = _COMPENSATION_SHARES
        #: the cuboid at level 4, a goal hinge: first look for one whose fingers' lower links
        #: clear the cuboid at the goal pose in the goal orientation, then (none found) for one
        #: that clears it at the goal in its orientation now. L4 goal 7 after its roll: finger
        #: 1's lower link lay on the cuboid at the goal and held it 40 deg off across the
        #: hinge line. On the 20 level-4 goals mean 0.0680 -> 0.0590 (goals 5 / 19 0.040 /
        #: 0.320 -> 0.013 / 0.157, goal 7 0.117 -> 0.126, the rest unchanged). Only the goal
        #: orientation (no second pass): 0.0837, with a drop on goal 16
        self.goal_link_check = True
        #: the cuboid at level 4, a roll regrasp with the goal far: roll it on the way over
        #: the goal and set it down there (:meth:`_cuboid_roll`). The goals that need a roll
        #: ran out of time: the last grasp began 12 s in, and carried 18-21 cm (L4 goals 1
        #: and 11) the cuboid was still 15 mm / 46 deg off at 15 s. On the 20 level-4 goals
        #: mean 0.0590 -> 0.0585, median 0.0445 -> 0.0301, success 35 -> 55 % (goals 1 / 8 /
        #: 11 / 12 / 16 / 17 0.041 / 0.096 / 0.158 / 0.077 / 0.070 / 0.044 -> 0.016 / 0.020 /
        #: 0.110 / 0.014 / 0.015 / 0.029; goals 10 / 14 0.101 / 0.014 -> 0.256 / 0.129)
        self.roll_carry = True
        #: the cuboid, hung from its hinge: the controller damps its swing about the hinge
        #: line (:attr:`TriFingerController.swing_damping`), once the reference is over and,
        #: at level 4, except while the resting finger's nudge is on a face (the nudging tip
        #: is a stop the swing model does not know). On at level 4 since session 31: on the
        #: fresh goals 300-339 / 340-379 0.1401 / 0.0954 -> 0.1229 / 0.0935, and on 540-579,
        #: by a rule set before that run (its mean must go down), 0.1630 -> 0.1396 (goals
        #: 551 / 560 / 562 0.336 / 0.604 / 0.384 -> 0.055 / 0.078 / 0.045, 542 0.053 ->
        #: 0.240). Fresh goal 509 without it: hung at the goal the cuboid swung ±15 deg about
        #: the line at ~2 Hz for 2 s, and a tip lost the grasp at 14.3 s (0.467).
        #: Before, it was off at level 4 since an early version; on, it damps the swing (L4
        #: goal 13: ±7.5 deg at 0.45 s, undamped, to still within ~1 s), but the cuboid
        #: then rests where the contacts' friction holds it, and on the
        #: 20 level-4 goals (v5 code, mean 0.0585) it was 0.0807 (swing regulated to straight
        #: down; goal 18 dropped 0.051 -> 0.40, goal 0 0.008 -> 0.072, goal 3 0.031 -> 0.011),
        #: 0.0678 with the nudge off too; at 2d3678d (0.0590), regulated to its 1 s mean: 0.0727.
        #: On at levels 1-3 (the cuboid held at its goal, no nudge there): at level 2 (the goal
        #: in the air) the cuboid kept swinging ±20 deg about the line with its centre ±3 mm
        #: (held-out goal 29: 0.0064); held-out goals 20-39 0.0015 -> 0.0006, goals 0-19
        #: 0.0008 -> 0.0006. Only with a fresh camera sample (the swing's angle and rate come
        #: from the camera, which two fingertips cannot replace): with the noisy camera (90 ms
        #: late) the damping drove the swing, level 2 on goals 0-19 0.0051 -> 0.21. On the
        #: fresh goals 200-239, L1-3 0.0027 / 0.0006 / 0.0059 with it, 0.0026 / 0.0010 /
        #: 0.0015 without: level 2 needs it (4 goals 0.0007 -> 0.002-0.006 without), but at
        #: level 3 goal 234 the damped hold at the goal oscillated (~2.5 Hz, growing) until
        #: the QP failed at 11.3 s (0.177; 0.0026 without): a finger held it with a joint at
        #: its limit, which the limit check (below) keeps out of the placements (0.0015)
        self.swing_damping = self.cuboid_reach or self.cuboid_l4
        #: the cuboid at levels 1-3: a placement whose finger would reach its contact at the
        #: end of the move (the goal, an intermediate point) with a joint within
        #: _LIMIT_MARGIN_RAD of a position limit is out of reach
        #: (:meth:`~wbc.trifinger.reach.FingerReach.residuals`). At level 3 goal 234 finger 0
        #: held the cuboid at the goal with its middle joint at its limit (0 rad): the QP
        #: could not realise the swing damping's force across the hinge line (the finger can
        #: move its tip one way only), the damped hold oscillated and failed (0.177; 0.0015
        #: with the check). Checked where it lies too, it was mixed: fresh goals 280-319 L1-3
        #: 0.0069 / 0.0008 / 0.0011 -> 0.0027 / 0.0008 / 0.0011, but 360-399 0.0027 / 0.0006 /
        #: 0.0031 -> 0.0028 / 0.0154 / 0.0033 (L2 goal 361 0.0024 -> 0.59: after a QP failure
        #: a different placement, whose Into timed out twice). At the end of the move only,
        #: goals 234 / 310 / 361 give 0.0015 / 0.0088 / 0.0024 (the variant was chosen on
        #: them), and the fresh goals 400-439, measured after, 0.0025 / 0.0007 / 0.0048
        #: without it, 0.0024 / 0.0007 / 0.0016 with it (L3 goal 406 0.126 -> 0.0008). Off at
        #: level 4 (checked at both ends, goals 180-219: 0.1998 against 0.1966)
        self.limit_check = self.cuboid_reach
        #: the cuboid at level 4, a goal hinge that swings it far as it leaves the table: turn
        #: it up about its far bottom edge first (:meth:`_pivot`), and allow hinges with a
        #: swing up to PIVOT_MAX_SWING_RAD. Lifted at once, L4 goal 51's 77-deg hinge swung
        #: it +-40 deg and its contacts slid 25 mm along the faces (a QP failure at 3.7 s);
        #: stood up first, it was held to the end. On 60 goals (0-19 / 20-39 / 40-59, the
        #: pivot developed on 40-59), with avoid_failed and the offset drop check: mean
        #: 0.0781 / 0.1750 / 0.2268 without it, 0.0660 / 0.1943 / 0.1428 with it (0.0987 /
        #: 0.1783 / 0.1861 with the pivot but the old 65 / 80 deg limits)
        self.pivot = True
        #: the cuboid at level 4: a hinge or roll grasp that failed (dropped, no QP solution,
        #: an Into that timed out) is not planned again in this episode (:meth:`_failed`).
        #: On the 60 goals with the pivot: 0.0853 / 0.2007 / 0.1392 without it, 0.0660 /
        #: 0.1943 / 0.1428 with it
        self.avoid_failed = True
        self._failed_plans: list[GraspPlan] = []
        #: the cuboid at level 4: the nudging fingertip presses into its face and, once its
        #: sensor feels it, joins the grasp QP (:meth:`_hold_with`): the three contacts
        #: control the orientation about the hinge line too. The nudge alone pushes it as a
        #: position-controlled stop, with ~0.04 N (L4 goal 9: 22 deg off to the end). On the
        #: 60 goals (0-19 / 20-39 / 40-59) mean 0.0660 / 0.1943 / 0.1428 without it, 0.0611
        #: / 0.1803 / 0.1717 with it, success 35 / 15 / 25 -> 65 / 30 / 40 %, median 0.055 /
        #: 0.093 / 0.089 -> 0.024 / 0.080 / 0.080; training goals 41 and 47 were dropped
        #: after QP failures (0.083 / 0.094 -> 0.621 / 0.441). Back to two fingers on a run of
        #: failed ticks while three held, instead of the Reset: 0.0736 / 0.1854 / 0.1797
        self.three_finger_hold = True
        #: ... but only if the orientation error to the goal is below this [rad] as the nudge
        #: begins (None: at any error); above it the nudge pushes as a stop, as without the
        #: three-finger hold. The three contacts hold for a fine correction: on the fresh
        #: goals 180-219 every join more than 50 deg off the goal (5 of 17 joins, 53-178 deg
        #: off as they joined) ended in a QP failure within ~1 s and a drop; the joins that
        #: worked were at most 43 deg off. Mean 0.1966 -> 0.1722 there, and on the fresh goals
        #: 220-259 (measured after the gate was set) 0.1661 -> 0.1582 (success 25 % both).
        #: Without the three-finger hold at all: 0.1547 on 180-219 but 0.1665 on 220-259
        self.join_max_error_rad = _JOIN_MAX_ERROR_RAD
        #: ... and a run of _FALLBACK_TICKS QP failures while three fingers hold goes back to
        #: Reset, as with two (False: it carries on, the safe torque on those ticks). Off, on
        #: the 60 goals: 0.0635 / 0.1933 / 0.1705 against 0.0611 / 0.1803 / 0.1717 (goals 4 /
        #: 30 / 39 / 59 0.043 / 0.067 / 0.030 / 0.013 -> 0.090 / 0.294 / 0.088 / 0.048)
        self.joined_fallback_reset = True
        #: ... and a run of ticks ``joined_retry_limit_s`` long that only the regularised
        #: retry solved (``Gains.joined_retry_regularization``) while three hold goes back to
        #: Reset too
        self.joined_retry_limit_s = _RETRY_RUN_S
        self._holding: tuple[int, ...] = ()
        self._tips_local = np.zeros((0, 3))
        self._normals_local = np.zeros((0, 3))
        self.tip_velocities = np.zeros((3, 3))
        self.touch = np.zeros(3)
        self.t = 0.0
        self.plan: GraspPlan | None = None
        self.primitives: list[Primitive] = []
        self.result = None
        self.events: list[str] = []
        self._traj: MinJerk | None = None
        self._ref: PoseReference | PivotReference | None = None
        self._last_touch_t = 0.0
        self._touch_since: float | None = None
        self._held_since: float | None = None
        self._nudge: Nudge | None = None
        s = {
            "reset": State(3.0, on_enter=self._enter_reset, on_update=self._update_free),
            "align": State(3.0, on_enter=self._enter_align, on_update=self._update_free),
            "lower": State(2.0, on_enter=self._enter_lower, on_update=self._update_free),
            "into": State(2.0, on_enter=self._enter_into, on_update=self._update_into),
            "goal": State(None, on_enter=self._enter_goal, on_update=self._update_goal),
            "place": State(4.0, on_enter=self._enter_place, on_update=self._update_goal),
            "rest": State(None, on_enter=self._enter_reset, on_update=self._update_free),
        }
        self.fsm = StateMachine(s, "reset")
        self.fsm.add_transition("reset", "align", self._reset_done, reason="fingers up")
        self.fsm.add_transition("align", "lower", self._traj_done, reason="above the faces")
        self.fsm.add_transition("lower", "into", self._traj_done, reason="at the faces")
        self.fsm.add_transition("into", "goal", self._closed, reason="sensors tripped")
        self.fsm.add_transition("goal", "place", self._primitive_done, reason="primitive done")
        self.fsm.add_transition("place", "rest", self._set_down_done, reason="set down at the goal")
        self.fsm.add_transition("place", "reset", self._placed, reason="placed")
        self.fsm.add_transition("rest", "reset", self._off_goal, reason="moved off the goal")

    # ------------------------------------------------------------------ per tick
    def step(self, t: float, q: np.ndarray, v: np.ndarray, sensors: dict, camera) -> np.ndarray:
        """One control tick: estimate, state machine, QP. Returns the torques (9,) [N·m]."""
        self.t = t
        self._q = q
        m, d = self._model, self._data
        pin.forwardKinematics(m, d, q, v)
        pin.updateFramePlacements(m, d)
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for k, f in enumerate(self._tip_ids):
            self.tips[k] = d.oMf[f].translation
            self.tip_velocities[k] = pin.getFrameVelocity(m, d, f, lwa).linear
        self.touch = np.array([sensors[f"fingertip{i}_touch"][0] for i in range(3)])
        self._camera_position = camera[0]
        self.estimator.update(t, camera, self.tips, self.tip_velocities)
        self.fsm.step(t, self)
        self.result = self.ctrl.solve(q, v, t)
        return self.result.tau

    @property
    def state(self) -> str:
        return self.fsm.state

    joined_retry_limit_s = _PositiveOrNone(
        "number",
        "s",
        """Cuboid L4, three fingers holding: a run of ticks this long [s] that only the
        regularised retry solved goes back to Reset; None for no limit (see _RETRY_RUN_S).""",
    )
    episode_end_s = _PositiveOrNone(
        "time",
        "s",
        """The episode's length [s] if the controller is told it (the benchmark's episodes
        have a fixed length; :func:`~wbc.trifinger.episode.run_episode` sets it), else None.""",
    )
    endgame_s = _PositiveOrNone(
        "time",
        "s",
        """The cuboid at level 4 with :attr:`episode_end_s` known: within this [s] of the
        episode's end a placed primitive (a roll, a carry) under way is not finished and put
        down; the grasp carries the object to the goal position as it is and holds it there
        to the end (:meth:`_hold_to_end`). None: off.""",
    )
    join_max_error_rad = _PositiveOrNone(
        "angle",
        "rad",
        """Cuboid L4: a nudge joins the grasp only if the cuboid is less than this [rad] off
        its goal orientation as the nudge begins; None for any error.""",
    )

    @property
    def roll_compensation_shares(self) -> tuple[float, ...]:
        """Cuboid L4, with :attr:`roll_compensation`: the shares of the predicted rolling
        tried, in this order, until the moved tips keep clear of the table (``(1.0,)``: all
        or nothing). Each in (0, 1]; at least one."""
        return self._roll_compensation_shares

    @roll_compensation_shares.setter
    def roll_compensation_shares(self, shares) -> None:
        try:
            if isinstance(shares, str) or any(isinstance(x, (bool, str)) for x in shares):
                raise TypeError
            values = tuple(float(x) for x in shares)
        except (TypeError, ValueError):
            raise InvalidInput(
                f"roll_compensation_shares must be a sequence of numbers in (0, 1], got {shares!r}"
            ) from None
        if not values or not all(0.0 < x <= 1.0 for x in values):
            raise InvalidInput(
                f"roll_compensation_shares must be one or more numbers in (0, 1], got {shares!r}"
            )
        self._roll_compensation_shares = values

    # ------------------------------------------------------------------ helpers
    def _object_rotation(self) -> np.ndarray:
        return self.estimator.estimate.rotation

    def _update_free(self, _ctx=None) -> None:
        p, v, a = self._traj(self.t)
        self.ctrl.set_free_targets(p, v, a)

    def _traj_done(self, _ctx=None) -> bool:
        return self._traj is not None and self._traj.done(self.t)

    def _current_primitive(self) -> Primitive:
        return self.primitives[0]

    def _make_primitives(self) -> None:
        est = self.estimator.estimate
        self._hinge_plan = self._hinge_planned = None
        if self.cuboid_l4:
            self._cuboid_l4_primitives()
            return
        if self.level == 4 and self.rotation_strategy == "decompose":
            half = self.ctrl.object_half_sizes
            self.primitives = decompose_rotation(
                est.rotation,
                self.goal.position,
                self.goal_rotation,
                lift_height_m=float(np.sqrt(2.0) * np.max(half)) + _FLIP_CLEARANCE_M,
            )
        elif self.level == 4:
            # one grasp: along the geodesic to the goal orientation, at most max_in_hand_rad
            self.primitives = []
            start = est.rotation
            if self._needs_centring():
                # no finger placement reachable where it lies (at the arena edge): two fingers
                # carry it towards the arena centre first, put it down there, grasp it again
                self.primitives.append(self._move_to_turn_point("centre", start))
            elif self.rotation_strategy == "regrasp":
                mid, _, _ = regrasp_rotation(
                    start, self.goal_rotation, max_turn_rad=self.max_in_hand_rad
                )
                if mid is not None and self._turn_aware_grasp():
                    if self._carry_first(mid):
                        # a face out of reach here: carry it to the turn point's foot first,
                        # put it down there and grasp it again for the turn
                        self.primitives.append(self._move_to_turn_point("carry", start))
                    else:
                        # turned where it lies: an intermediate whose grasp the fingers reach
                        mid = self._reachable_mid(start, mid)
                if mid is not None:
                    # turn just clear of the table where it is, put it down face-up, let go
                    z = float(np.linalg.norm(self.ctrl.object_half_sizes)) + _TURN_CLEARANCE_M
                    self.primitives.append(
                        Primitive("turn", np.array([np.nan, np.nan, z]), mid, None, True)
                    )
                    start = mid
            turn = pin.log3(self.goal_rotation @ start.T)
            angle = float(np.linalg.norm(turn))
            rotation = self.goal_rotation
            if angle > self.max_in_hand_rad:
                rotation = pin.exp3(turn * (self.max_in_hand_rad / angle)) @ start
            self.primitives.append(Primitive("goal", self.goal.position, rotation, None, False))
        else:
            self.primitives = [Primitive("goal", self.goal.position, est.rotation, None, False)]
            self._via_yaw = 0.0
            found = self._cuboid_via(turns=True) if self.cuboid_reach else None
            if found is not None:
                # no pair of fingers reaches the cuboid both here and at the goal: carry it to
                # a point from which one does (turned about the vertical on the way if it must
                # be: levels 1-3 leave its orientation free), put it down there, grasp it again
                via, self._via_yaw = found
                turned = self._yawed(est.rotation, self._via_yaw)
                self.primitives.insert(0, Primitive("carry", via, turned, None, True))
                self._last_via = via
            elif self.cuboid_reach and self.cuboid_slide and self._slides < _MAX_SLIDES:
                via = self._cuboid_slide_via()
                if via is not None:
                    # no pair reaches its long faces here: slid by its end faces first
                    self._slides += 1
                    self.primitives.insert(0, Primitive("centre", via, est.rotation, None, True))

    def _cuboid_l4_primitives(self) -> None:
        """The cuboid at level 4: the goal hinge where it lies, else a roll first, else a
        hinge with a larger swing, else carried to the goal at the best yaw."""
        est = self.estimator.estimate
        pair = self._cuboid_hinge()
        if pair is not None:
            self._hinge_planned, self._hinge_plan = pair
            self.primitives = [
                Primitive("goal", self.goal.position, self.goal_rotation, None, False)
            ]
            return
        roll = self._cuboid_roll() if self._rolls < MAX_ROLLS else None
        if roll is None:
            # no roll helps (the goal stands it on an end): a hinge with a larger swing
            pair = self._cuboid_hinge(max(HINGE_LAST_SWING_RAD, self._max_swing()))
            if pair is not None:
                self._hinge_planned, self._hinge_plan = pair
                self.primitives = [
                    Primitive("goal", self.goal.position, self.goal_rotation, None, False)
                ]
                return
        else:
            # no hinge from this face: roll it onto the long face that has one (hung
            # from its end faces, it swings over as it comes off the table), put it down
            self._hinge_plan, rolled, at = roll
            self._hinge_planned = self._hinge_plan
            self.primitives = [Primitive("turn", at, rolled, None, True)]
            return
        if self.rolling_check:
            # every hinge and roll rolls a contact off its face: the first of them after all
            self.rolling_check = False
            try:
                self._cuboid_l4_primitives()
            finally:
                self.rolling_check = True
            return
        rotation = self._best_yaw(est.rotation)
        self.primitives = [Primitive("goal", self.goal.position, rotation, None, False)]
        found = self._cuboid_via()
        if found is not None:
            via = found[0]
            self.primitives.insert(0, Primitive("carry", via, est.rotation, None, True))
            self._last_via = via
        return

    def _best_yaw(self, rotation: np.ndarray) -> np.ndarray:
        """``rotation`` turned about the vertical to be nearest to the goal orientation (the
        yaw at most 90 deg: the two-finger grasp turns no further)."""
        yaws = np.radians(np.arange(-90.0, 90.1, 2.0))
        z = np.array([0.0, 0.0, 1.0])
        turned = np.stack([pin.exp3(z * a) @ rotation for a in yaws])
        return turned[int(np.argmin(rotation_angles(self.goal_rotation, turned)))]

    def _max_swing(self) -> float:
        """The largest swing [rad] of a goal hinge as the cuboid comes off the table: with
        the :attr:`pivot` it is stood up about an edge first, and comes off at rest."""
        return PIVOT_MAX_SWING_RAD if self.pivot else HINGE_MAX_SWING_RAD

    def _hinge_options(
        self, rotation: np.ndarray, position: np.ndarray, max_swing: float | None = None
    ) -> list[tuple[float, int, np.ndarray]]:
        """:func:`~wbc.trifinger.hinge.hinge_options` of the cuboid resting at ``rotation``,
        ``position`` [m], for this goal (a swing of at most ``max_swing`` [rad], default
        :meth:`_max_swing`)."""
        max_swing = self._max_swing() if max_swing is None else max_swing
        return hinge_options(
            self.ctrl.object_half_sizes,
            self.ctrl.tip_radius,
            rotation,
            position,
            self.goal_rotation,
            max_swing,
        )

    def _cuboid_hinge(self, max_swing: float | None = None) -> tuple[GraspPlan, GraspPlan] | None:
        """The cuboid at level 4: the first of :meth:`_hinge_options` (swing at most
        ``max_swing`` [rad], default :meth:`_max_swing`) where it lies that both fingers
        reach, here and at the goal pose, their lower links clear of the cuboid there (see
        :attr:`goal_link_check`), and that has not failed (:meth:`_failed`). Returns (that
        plan, the plan to take: its contacts moved against their rolling with
        :attr:`roll_compensation`), or None if there is none. A failure is remembered by the
        first (:meth:`_failed` compares candidates before the compensation too)."""
        est = self.estimator.estimate
        reach = self._reach_now
        checks = [None]
        if reach is not None:
            goal = self.goal.position
            checks = [self._reach_fn(goal, hold=True, move_end=True)]
            if self.goal_link_check:
                checks.insert(0, self._reach_fn(goal, self.goal_rotation, hold=True, move_end=True))
        options = self._hinge_options(est.rotation, est.position, max_swing)
        for reach_at_goal in checks:
            for _, axis, offset in options:
                plan = plan_hinge_grasp(
                    self.ctrl.object_half_sizes,
                    est.position,
                    est.rotation,
                    axis,
                    offset,
                    tip_radius=self.ctrl.tip_radius,
                    goal_position=self.goal.position,
                    goal_rotation=self.goal_rotation,
                    reach=reach,
                    reach_at_goal=reach_at_goal,
                )
                if (
                    plan.unreachable == 0
                    and not self._failed(plan)
                    and not self._rolls_off(plan, axis, self.goal.position, self.goal_rotation)
                ):
                    return plan, self._compensated(plan, axis) if self.roll_compensation else plan
        return None

    def _failed(self, plan: GraspPlan) -> bool:
        """With :attr:`avoid_failed`: ``plan`` has the fingers of a hinge or roll grasp that
        failed in this episode and its contacts within _SAME_PLAN_M of that one's (object
        frame). L4 goal 33 (held out): the same goal hinge four times, its tip on the top
        edge each time and the QP without a solution at once."""
        if not self.avoid_failed:
            return False
        for old in self._failed_plans:
            if old.fingers == plan.fingers and old.points_local.shape == plan.points_local.shape:
                if np.max(np.abs(old.points_local - plan.points_local)) < _SAME_PLAN_M:
                    return True
        return False

    def _compensated(self, plan: GraspPlan, axis: int) -> GraspPlan:
        """Cuboid L4, a goal hinge: ``plan`` with its contacts moved against the rolling
        predicted on the way to the goal (:meth:`_rolling`,
        :func:`~wbc.trifinger.hinge.compensated_contacts`), so that they arrive where the
        hinge offset hangs it in the goal orientation; ``plan`` itself without the reach
        check. A moved tip may not come closer to the table than the planned ones (or than
        14 mm): then the largest of :attr:`roll_compensation_shares` of the predicted
        rolling whose tips keep that, or ``plan`` itself if none does."""
        if not self.reach_check:
            return plan
        est = self.estimator.estimate
        shifts = self._rolling(plan, axis, self.goal.position, self.goal_rotation)
        low = min(float(np.min((est.position + plan.tips_local @ est.rotation.T)[:, 2])), 0.014)
        for share in self.roll_compensation_shares:
            points, tips = compensated_contacts(
                self.ctrl.object_half_sizes,
                axis,
                plan.points_local,
                plan.normals_local,
                share * shifts,
                self.ctrl.tip_radius,
            )
            if float(np.min((est.position + tips @ est.rotation.T)[:, 2])) >= low:
                return replace(plan, points_local=points, tips_local=tips)
        return plan

    def _rolls_off(
        self,
        plan: GraspPlan,
        axis: int,
        position: np.ndarray,
        rotation: np.ndarray,
        start: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> bool:
        """Cuboid L4: the contacts of the two-finger ``plan`` on the faces ±``axis`` would
        roll off their faces (more than ROLL_PAST_EDGE_M past an edge) on the way from
        ``start`` (position [m], rotation; default: where it is) to ``position`` [m],
        ``rotation`` (:meth:`_rolling`). False without the reach check or with
        rolling_check off."""
        if not (self.rolling_check and self.reach_check):
            return False
        shifts = self._rolling(plan, axis, position, rotation, start)
        return not stays_on_faces(self.ctrl.object_half_sizes, axis, plan.points_local, shifts)

    def _rolling(
        self,
        plan: GraspPlan,
        axis: int,
        position: np.ndarray,
        rotation: np.ndarray,
        start: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """Cuboid L4: how far (2, 3) [m] (object frame) the contacts of the two-finger
        ``plan`` on the faces ±``axis`` roll on the way from ``start`` (position [m],
        rotation; default: where it is) to ``position`` [m], ``rotation``
        (:func:`~wbc.trifinger.hinge.rolling_shifts`; the tips' frames from the fingers' IK
        at both ends, from the configuration now)."""
        est = self.estimator.estimate
        p0, r0 = (est.position, est.rotation) if start is None else start
        f = list(plan.fingers)
        rots = []
        q = self._q
        for at, r in ((np.asarray(p0), r0), (np.asarray(position), rotation)):
            targets = self.tips.copy()
            targets[f] = at + plan.tips_local @ r.T
            q, _ = self._finger_reach.solve(q, targets)  # its data: the frames at q
            oMf = self._finger_reach.data.oMf
            rots.append(np.array([oMf[self._tip_ids[i]].rotation for i in f]))
        swung = swung_rotation(axis, r0, rotation)
        return rolling_shifts(
            self.ctrl.tip_radius, plan.normals_local, swung, rotation, rots[0], rots[1]
        )

    def _cuboid_roll(self) -> tuple[GraspPlan, np.ndarray, np.ndarray] | None:
        """The cuboid at level 4 with no goal hinge where it lies: the first regrasp of
        :func:`~wbc.trifinger.hinge.roll_options` that both fingers reach (hung from its end
        faces). With :attr:`roll_carry` and the goal more than _ROLL_CARRY_MIN_M away it
        is rolled on the way over the goal and set down there, if the fingers reach it
        there too (else where it lies). (plan, orientation to set it down in, where it
        rolls (3,) [m]: NaN x, y where it lies), or None if there is none."""
        est = self.estimator.estimate
        far = np.linalg.norm(self.goal.position[:2] - est.position[:2]) > _ROLL_CARRY_MIN_M
        if self.roll_carry and far and self.reach_check and self._reach_now is not None:
            found = self._cuboid_roll_at(np.r_[self.goal.position[:2], ROLL_HEIGHT_M])
            if found is not None:
                return found
        return self._cuboid_roll_at(None)

    def _cuboid_roll_at(
        self, over: np.ndarray | None
    ) -> tuple[GraspPlan, np.ndarray, np.ndarray] | None:
        """:meth:`_cuboid_roll`, rolled at ``over`` (3,) [m] (checked for reach there), or
        where it lies (None)."""
        est = self.estimator.estimate
        half = self.ctrl.object_half_sizes
        long = int(np.argmax(half))
        moving = over is not None
        at = over if moving else np.r_[est.position[:2], ROLL_HEIGHT_M]
        where = at if moving else np.r_[np.nan, np.nan, ROLL_HEIGHT_M]  # the primitive's
        options = roll_options(
            half,
            self.ctrl.tip_radius,
            est.rotation,
            est.position,
            self.goal_rotation,
            MAX_ROLLS - self._rolls,
            self._max_swing(),
        )
        reach = self._reach_now
        first = None
        for _, offset, end in options:
            plan = plan_hinge_grasp(
                half,
                est.position,
                est.rotation,
                long,
                offset,
                tip_radius=self.ctrl.tip_radius,
                goal_position=at if moving else None,
                goal_rotation=end,
                reach=reach,
                reach_at_goal=self._reach_fn(at, end, move_end=True) if moving else None,
            )
            if plan.unreachable or self._failed(plan) or self._rolls_off(plan, long, at, end):
                continue
            rest = np.r_[at[:2], float(np.abs(end[2]) @ half)]
            if not self.rolling_check or self._hinges_roll_off(rest, end):
                first = first or (plan, end, where)  # its goal hinges would all roll off
                continue
            return plan, end, where
        return first

    def _hinges_roll_off(self, position: np.ndarray, rotation: np.ndarray) -> bool:
        """Cuboid L4: every goal hinge of :meth:`_hinge_options` for the cuboid resting at
        ``position`` [m], ``rotation`` (the fingers as :func:`plan_hinge_grasp` assigns
        them, reach not checked) rolls a contact off its face (:meth:`_rolls_off`)."""
        for _, axis, offset in self._hinge_options(rotation, position):
            plan = plan_hinge_grasp(
                self.ctrl.object_half_sizes,
                position,
                rotation,
                axis,
                offset,
                tip_radius=self.ctrl.tip_radius,
                goal_position=self.goal.position,
                goal_rotation=self.goal_rotation,
            )
            if not self._rolls_off(
                plan, axis, self.goal.position, self.goal_rotation, (position, rotation)
            ):
                return False
        return True

    def _move_to_turn_point(self, kind: str, rotation: np.ndarray) -> Primitive:
        """A placed primitive (``"carry"`` lifted, ``"centre"`` slid) that takes the object,
        at its height now and in ``rotation``, to the turn point's foot."""
        centre = np.asarray(self.turn_point_m, dtype=float)
        foot = np.r_[centre[:2], self.estimator.estimate.position[2]]
        return Primitive(kind, foot, rotation, None, True)

    def _reach_fn(
        self,
        position: np.ndarray | None = None,
        rotation: np.ndarray | None = None,
        hold: bool = False,
        move_end: bool = False,
    ):
        """Level 4 and the cuboid: ``reach(finger, points)`` for :func:`plan_grasp` (IK from
        the current configuration; a posture whose lower link runs into the object, at
        ``position`` [m] in ``rotation`` (default: where it is, in its orientation now), is
        out of reach; with ``hold`` and :attr:`hold_check`, so is one that cannot hold it
        there, squeezed with the grasp's force and carrying half its weight; with
        ``move_end`` (the end of a move: the goal, an intermediate point) and
        :attr:`limit_check`, so is one with a joint within _LIMIT_MARGIN_RAD of a position
        limit, where the fingers must follow the held object; where it lies they only reach
        it), or None."""
        if not self.reach_check or (self.level != 4 and not self.cuboid_reach):
            return None
        est = self.estimator.estimate
        at = est.position if position is None else np.asarray(position, dtype=float)
        rot = est.rotation if rotation is None else np.asarray(rotation, dtype=float)
        box = (at.copy(), rot.copy(), self.ctrl.object_half_sizes)
        q = self._q.copy()
        cache: dict = {}
        hold_force = None
        if hold and self.hold_check:
            weight = self.ctrl.object_mass * GRAVITY_MPS2
            hold_force = (self.gains.squeeze_force_N, 0.5 * weight)
        margin = _LIMIT_MARGIN_RAD if self.limit_check and move_end else 0.0

        def reach(i: int, points: np.ndarray) -> np.ndarray:
            key = (i, np.asarray(points, dtype=float).tobytes())
            if key not in cache:
                cache[key] = self._finger_reach.residuals(
                    q,
                    i,
                    points,
                    box,
                    shaft_check=self.shaft_check,
                    hold_force=hold_force,
                    limit_margin_rad=margin,
                )
            return cache[key]

        return reach

    def _reachable_mid(self, start: np.ndarray, mid: np.ndarray) -> np.ndarray:
        """Level 4 regrasp: ``mid``, unless its turn-aware grasp has a finger out of reach or
        on a face turning down (n_z < -0.5 at the end): then the face-up intermediate, of
        those with both turns within max_in_hand_rad, whose grasp has neither (lowest
        placement cost + larger turn [rad]); ``mid`` if there is none."""
        reach = self._reach_now
        if reach is None:
            return mid
        est = self.estimator.estimate
        half, r = self.ctrl.object_half_sizes, self.ctrl.tip_radius

        def score(m: np.ndarray) -> tuple[bool, float]:
            plan = plan_grasp(
                half, est.position, start, tip_radius=r, final_rotation=m, reach=reach
            )
            down = float(np.min((plan.normals_local @ m.T)[:, 2])) < -0.5
            return plan.unreachable == 0 and not down, plan.cost

        if score(mid)[0]:
            return mid
        mids = face_up_rotations(72)
        worst = np.maximum(rotation_angles(start, mids), rotation_angles(self.goal_rotation, mids))
        best, best_cost = mid, np.inf
        ok = np.flatnonzero(worst <= self.max_in_hand_rad)
        for k in ok[np.argsort(worst[ok])]:
            if worst[k] >= best_cost:
                break  # sorted: no later candidate can beat it (cost >= 0)
            good, c = score(mids[k])
            if good and c + worst[k] < best_cost:
                best, best_cost = mids[k], c + worst[k]
        return best

    def _two_finger_plan(
        self,
        start: np.ndarray,
        end: np.ndarray,
        reach,
        margin_m: float = 0.0,
        *,
        start_rotation: np.ndarray | None = None,
        end_rotation: np.ndarray | None = None,
        pair_axis: int | None = None,
    ) -> GraspPlan:
        """The cuboid's placement at ``start`` [m] in ``start_rotation`` for a move to
        ``end`` [m] in ``end_rotation`` (both default: its orientation now), checked for
        reach at both (``reach`` at ``start``, a new one at ``end`` and ``margin_m`` past
        it); on the faces of body axis ``pair_axis`` (default the long faces)."""
        est_r = self.estimator.estimate.rotation
        return plan_grasp(
            self.ctrl.object_half_sizes,
            start,
            est_r if start_rotation is None else start_rotation,
            goal_position=end,
            tip_radius=self.ctrl.tip_radius,
            reach=reach,
            reach_at_goal=self._reach_beyond(start, end, margin_m, end_rotation),
            goal_rotation=end_rotation,
            min_facing_cos=_FACING_COS,
            n_fingers=2,
            pair_axis=pair_axis,
            press_m=self._press_check_m,
        )

    def _carry_yaw(self, prim: Primitive) -> float:
        """Cuboid, levels 1-3: the turn about the vertical [rad] of ``prim`` if it is the carry
        to an intermediate point (:meth:`_cuboid_via`), else 0."""
        return self._via_yaw if self.cuboid_reach and prim.kind == "carry" else 0.0

    @staticmethod
    def _yawed(rotation: np.ndarray, yaw: float) -> np.ndarray:
        """``rotation`` turned by ``yaw`` [rad] about the vertical."""
        return pin.exp3(np.array([0.0, 0.0, float(yaw)])) @ rotation

    def _reach_beyond(
        self,
        start: np.ndarray,
        end: np.ndarray,
        margin_m: float = 0.0,
        rotation: np.ndarray | None = None,
    ):
        """Cuboid: ``reach(finger, points)`` of the contact points moved with the object to
        ``end`` [m] (in ``rotation``, default its orientation now): the larger residual at
        ``end`` and at ``margin_m`` further along the move (horizontally; a carry to an
        intermediate point checks _VIA_MARGIN_M: at the edge of the reach it stopped short),
        each with the object there as the obstacle."""
        end = np.asarray(end, dtype=float)
        d = end[:2] - np.asarray(start, dtype=float)[:2]
        n = float(np.linalg.norm(d))
        beyond = end.copy()
        if n > 1e-6:
            beyond[:2] += margin_m * d / n
        at_end = self._reach_fn(end, rotation, move_end=True)
        past = self._reach_fn(beyond, rotation, move_end=True)
        if at_end is None:
            return None

        def reach(i: int, points: np.ndarray) -> np.ndarray:
            points = np.asarray(points, dtype=float)
            return np.maximum(at_end(i, points), past(i, points + (beyond - end)))

        return reach

    def _cuboid_via(self, turns: bool = False) -> tuple[np.ndarray, float] | None:
        """Cuboid: None if a pair of fingers reaches it where it lies and at the goal (or it
        was just carried to an intermediate point); else ``(via, yaw)``: the intermediate
        point [m] on the table (within _VIA_RADIUS_M of the centre, least detour first) that
        a pair reaches from here and from which a pair reaches the goal, ``yaw`` 0; with
        ``turns``, if there is no such point, the first of _VIA_YAWS_RAD [rad] with which
        one is, the cuboid turned by it about the vertical on the carry there (and so on to
        the goal). None if there is none."""
        reach = self._reach_now
        if reach is None:
            return None
        start = self.estimator.estimate.position.copy()
        goal = np.asarray(self.goal.position, dtype=float)
        if self._two_finger_plan(start, goal, reach).unreachable == 0:
            return None
        if self._last_via is not None and np.linalg.norm(start - self._last_via) < _VIA_DONE_M:
            return None
        rotation = self.estimator.estimate.rotation
        for yaw in (0.0, *_VIA_YAWS_RAD) if turns else (0.0,):
            turned = None if yaw == 0.0 else self._yawed(rotation, yaw)  # None: as it is
            for via in _via_points(start, goal):
                first = self._two_finger_plan(start, via, reach, _VIA_MARGIN_M, end_rotation=turned)
                if first.unreachable:
                    continue
                # (the via point ends the carry there, so it has the end-of-move check for
                # the second grasp too)
                second = self._two_finger_plan(
                    via,
                    goal,
                    self._reach_fn(via, turned, move_end=True),
                    start_rotation=turned,
                    end_rotation=turned,
                )
                if second.unreachable == 0:
                    return via, float(yaw)
        return None

    def _cuboid_slide_via(self) -> np.ndarray | None:
        """Cuboid, levels 1-3: None if a pair of fingers reaches its long faces where it
        lies; else the intermediate point [m] on the table (as in :meth:`_cuboid_via`) to
        which a pair on its end faces slides it (reached here, there and _VIA_MARGIN_M past
        it), and from which a pair on its long faces reaches it and the goal; None if there
        is none."""
        reach = self._reach_now
        if reach is None:
            return None
        if self._plan_where_it_lies(reach=reach, min_facing_cos=_FACING_COS).unreachable == 0:
            return None
        start = self.estimator.estimate.position.copy()
        goal = np.asarray(self.goal.position, dtype=float)
        ends = self._end_axis()
        for via in _via_points(start, goal):
            slide = self._two_finger_plan(start, via, reach, _VIA_MARGIN_M, pair_axis=ends)
            if slide.unreachable:
                continue
            at_via = self._reach_fn(via, move_end=True)  # where the slide ends, as above
            if self._two_finger_plan(via, goal, at_via).unreachable == 0:
                return via
        return None

    def _end_axis(self) -> int:
        """The body axis through the object's end faces (its longest)."""
        return int(np.argmax(self.ctrl.object_half_sizes))

    def _needs_centring(self) -> bool:
        """Level 4: no three-finger placement is reachable at the object's pose and it lies
        more than _CARRY_M from the turn point."""
        reach = self._reach_now
        if reach is None or self._near_turn_point():
            return False
        return self._plan_where_it_lies(n_fingers=3, reach=reach).unreachable > 0

    def _near_turn_point(self) -> bool:
        """The object is within _CARRY_M of the turn point (horizontally)."""
        xy = self.estimator.estimate.position[:2]
        return bool(np.linalg.norm(xy - np.asarray(self.turn_point_m[:2])) < _CARRY_M)

    @property
    def _press_check_m(self) -> float:
        """How far into the face a placement's reach check presses the tips [m]
        (:attr:`press_check`; 0: not checked)."""
        return _PRESS_CHECK_M if self.press_check else 0.0

    def _plan_where_it_lies(self, **options) -> GraspPlan:
        """:func:`plan_grasp` at the object's estimated pose (``options`` passed on; with
        ``reach`` and :attr:`press_check`, the pressed tips checked too)."""
        if "reach" in options:
            options.setdefault("press_m", self._press_check_m)
        est = self.estimator.estimate
        return plan_grasp(
            self.ctrl.object_half_sizes,
            est.position,
            est.rotation,
            tip_radius=self.ctrl.tip_radius,
            **options,
        )

    def _carry_first(self, mid: np.ndarray) -> bool:
        """Level 4 regrasp, central turn: the turn-aware grasp for ``mid`` needs a face turned
        away from its finger (cos below _CARRY_COS) and the object is more than _CARRY_M from
        the turn point (the fingers reach more faces near the arena centre)."""
        if not self._central_turn() or self._near_turn_point():
            return False
        est = self.estimator.estimate
        plan = self._plan_where_it_lies(final_rotation=mid)
        n = plan.normals_world(est.rotation)[:, :2]
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-9)
        d = finger_directions(est.position)[list(plan.fingers)]
        return bool(np.min(np.sum(n * d, axis=1)) < _CARRY_COS)

    # ------------------------------------------------------------------ states
    def _enter_reset(self, _ctx=None) -> None:
        if self._in_into:
            self._into_failures += 1
        last = self.fsm.history[-1]
        failed = last.src in ("into", "goal") and last.reason.startswith(("fail", "timeout"))
        hinge = self._hinge_planned  # the failed hinge as planned, before the compensation
        if self.cuboid_l4 and failed and hinge is not None and self.plan is self._hinge_plan:
            self._failed_plans.append(hinge)
        self._in_into = False
        held = list(self.ctrl.fingers)
        normals_local = None if self.plan is None else self.plan.normals_local
        if held:
            self.ctrl.release()
            normals_local = self._normals_local  # the grasp's (a third finger's too)
        elif self.level == 4 and self.plan is not None and self._near_object():
            held = list(self.plan.fingers)  # a failed Into: off the faces first, too
        self.estimator.set_grasp((), self.tips, self.t)
        self._home_pending = self._up_pending = False
        if held and self.plan is not None:
            # first away from the faces (moving up along them would drag the object)
            est = self.estimator.estimate
            away = self.tips.copy()
            away[held] += _RETREAT_M * (normals_local @ est.rotation.T)[: len(held)]
            self._traj = MinJerk(self.tips, away, self.t, 0.15)
            self._home_pending = True
            return
        up = self.home_tips.copy()
        self._traj = MinJerk.with_speed(self.tips, up, self.t, self.gains.tip_speed_mps, 0.4)

    def _turn_aware_grasp(self) -> bool:
        """Level 4 in-hand turns (regrasp, direct): faces chosen for the start and the end."""
        # after a failed Into (a face out of reach), the next try takes the plain placement
        plain = self._into_failures % 2 == 1
        return (
            self.level == 4
            and self.rotation_strategy == "regrasp"
            and self.turn_aware_grasp
            and not plain
        )

    def _central_turn(self) -> bool:
        """Level 4 regrasp: in-hand turns happen at :attr:`turn_point_m`."""
        return self.level == 4 and self.rotation_strategy == "regrasp" and self.central_turn

    def _near_object(self) -> bool:
        """A finger of the plan is within 2 cm of the object's bounding sphere."""
        est = self.estimator.estimate
        reach = float(np.linalg.norm(self.ctrl.object_half_sizes)) + self.ctrl.tip_radius + 0.02
        d = np.linalg.norm(self.tips[list(self.plan.fingers)] - est.position, axis=1)
        return bool(np.any(d < reach))

    def _reset_done(self, _ctx=None) -> bool:
        if self._home_pending and self._traj_done():
            self._home_pending = False
            if self.level == 4:
                # straight up above the object first (going home on a slant can catch it)
                est = self.estimator.estimate
                top = est.position[2] + float(np.linalg.norm(self.ctrl.object_half_sizes))
                up = self.tips.copy()
                up[:, 2] = np.maximum(up[:, 2], top + _ABOVE_M)
                self._traj = MinJerk.with_speed(self.tips, up, self.t, self.gains.tip_speed_mps)
                self._up_pending = True
                return False
            self._traj = MinJerk.with_speed(
                self.tips, self.home_tips, self.t, self.gains.tip_speed_mps, 0.4
            )
        if self._up_pending and self._traj_done():
            self._up_pending = False
            if self.level == 4:
                return True  # clear above the object: Align goes on from here (not home)
            self._traj = MinJerk.with_speed(
                self.tips, self.home_tips, self.t, self.gains.tip_speed_mps, 0.4
            )
        settle = _RESET_SETTLE_L4_S if self.level == 4 else 0.5
        return self._traj_done() and self.fsm.time_in_state(self.t) > settle

    def _enter_align(self, _ctx=None) -> None:
        est = self.estimator.estimate
        self._reach_now = self._reach_fn()  # one IK cache for the placements of this Align
        self._make_primitives()  # from the object's pose now: what is left to do
        prim = self._current_primitive()
        goal_p = prim.position if prim.kind == "goal" else None
        reach_goal = goal_r = facing = None
        if self._hinge_plan is not None:
            self.plan = self._hinge_plan  # the cuboid at level 4, hung from a hinge
        elif (self.cuboid_reach or self.cuboid_l4) and self._reach_now is not None:
            goal_p = prim.position  # the goal, or a carry's intermediate point
            margin = _VIA_MARGIN_M if prim.kind in ("carry", "centre") else 0.0
            if self._carry_yaw(prim):
                goal_r = prim.rotation  # turned on the carry
            reach_goal = self._reach_beyond(est.position, goal_p, margin, goal_r)
            facing = _FACING_COS if reach_goal is not None else None
        elif self.cube_goal_reach and prim.kind == "goal" and self._reach_now is not None:
            goal_r = prim.rotation
            reach_goal = self._reach_fn(prim.position, goal_r, move_end=True)
        if self._hinge_plan is None:
            self.plan = plan_grasp(
                self.ctrl.object_half_sizes,
                est.position,
                est.rotation,
                goal_position=goal_p,
                rotation_axis=prim.axis,
                tip_radius=self.ctrl.tip_radius,
                turn=None if prim.axis is None else prim.rotation @ est.rotation.T,
                final_rotation=prim.rotation if self._turn_aware_grasp() else None,
                n_fingers=2 if prim.kind == "centre" else None,
                pair_axis=self._end_axis() if prim.kind == "centre" and self.cuboid_reach else None,
                reach=self._reach_now,
                reach_at_goal=reach_goal,
                goal_rotation=goal_r,
                min_facing_cos=facing,
                press_m=self._press_check_m,
            )
        at_face = self._pregrasp()
        top = est.position[2] + float(np.max(np.abs(est.rotation) @ self.ctrl.object_half_sizes))
        above = at_face.copy()
        above[:, 2] = np.maximum(at_face[:, 2], top + _ABOVE_M)
        targets = self.tips.copy()
        targets[list(self.plan.fingers)] = above
        targets[list(self.plan.resting)] = self.home_tips[list(self.plan.resting)]
        self._traj = MinJerk.with_speed(self.tips, targets, self.t, self.gains.tip_speed_mps)

    def _pregrasp(self) -> np.ndarray:
        est = self.estimator.estimate
        tips = self.plan.tips_world(est.position, est.rotation)
        return tips + _CLEARANCE_M * self.plan.normals_world(est.rotation)

    def _enter_lower(self, _ctx=None) -> None:
        targets = self._traj.end.copy()
        targets[list(self.plan.fingers)] = self._pregrasp()
        self._traj = MinJerk.with_speed(self.tips, targets, self.t, self.gains.tip_speed_mps)

    def _enter_into(self, _ctx=None) -> None:
        # free fingertip motion onto the faces, then deeper at _PRESS_SPEED_MPS until that
        # finger's sensor trips (each finger stops pressing on its own: balanced pushes); the
        # contacts and the force tasks start in Goal, when every finger touches
        est = self.estimator.estimate
        self._into_normals = self.plan.normals_world(est.rotation)
        self._into_faces = self.plan.tips_world(est.position, est.rotation)
        self._press_m = np.zeros(len(self.plan.fingers))
        self._into_last_t = self.t
        self._touch_since = None
        self._in_into = True

    def _update_into(self, _ctx=None) -> None:
        if (
            (self.cuboid_reach or self.cuboid_l4)
            and self.result is not None
            and self.result.fallback
        ):
            # the cuboid: no QP solution (a finger riding over an edge): back to Reset at
            # once (the Into timeout let the fallback torques push on for ~1 s)
            self.events.append(f"{self.t:.3f} s: QP fallback in Into")
            self.fsm.fail("QP fallback in Into")
            return
        f = list(self.plan.fingers)
        dt = self.t - self._into_last_t
        self._into_last_t = self.t
        pressing = self.touch[f] <= self.gains.touch_threshold_N
        self._press_m = np.minimum(self._press_m + pressing * _PRESS_SPEED_MPS * dt, _PRESS_M)
        targets = self.tips.copy()
        targets[f] = self._into_faces - self._press_m[:, None] * self._into_normals
        targets[list(self.plan.resting)] = self.home_tips[list(self.plan.resting)]
        self.ctrl.set_free_targets(targets)

    def _closed(self, _ctx=None) -> bool:
        touch = self.touch[list(self.plan.fingers)]
        touching = bool(np.all(touch > self.gains.touch_threshold_N))
        if self.weak_touch and not touching:
            # a finger at the end of its press that feels the object weakly (at the edge of
            # its reach) counts too: its force comes from the QP once the grasp is on
            weak = (touch > 0.3 * self.gains.touch_threshold_N) & (self._press_m >= _PRESS_M)
            touching = bool(np.all((touch > self.gains.touch_threshold_N) | weak))
        if not touching:
            self._touch_since = None
            return False
        if self._touch_since is None:
            self._touch_since = self.t
        return self.t - self._touch_since >= 0.03

    def _enter_goal(self, _ctx=None) -> None:
        self._in_into = False
        f = list(self.plan.fingers)
        self.estimator.set_grasp(self.plan.fingers, self.tips, self.t)
        est = self.estimator.estimate
        self.ctrl.grasp(self.plan.fingers, self.plan.normals_world(est.rotation))
        self.ctrl.couple()
        # the tips' places on the object: where they are now
        self._tips_local = (self.tips[f] - est.position) @ est.rotation
        self._normals_local = self.plan.normals_local
        self._holding = self.plan.fingers  # the plan's, and a third finger that joins them
        prim = self._current_primitive()
        position = prim.position.copy()
        nan = np.isnan(position)
        position[nan] = est.position[nan]
        rotation = prim.rotation if self.level == 4 else level_rotation(est.rotation)
        if self._carry_yaw(prim):
            rotation = self._yawed(rotation, self._carry_yaw(prim))  # turned on the carry
        turn = float(np.linalg.norm(pin.log3(rotation @ est.rotation.T)))
        turn_segment = None
        pivot = None
        start_r, start_t = est.rotation, self.t
        if prim.kind == "centre":
            # two fingers (a hinge through their contacts): slide it along the table, pressed
            # down a little (the table keeps it from swinging about the hinge)
            waypoints = [est.position, np.r_[position[:2], est.position[2] - _SLIDE_PRESS_M]]
            rotation = est.rotation
        elif self._central_turn() and turn > _CENTRAL_TURN_MIN_RAD:
            # up where it is, over to the turn point, turn there (the fingers have the most
            # torque to spare near the arena centre), then on to the goal
            centre = np.array(self.turn_point_m, dtype=float)
            if prim.kind == "turn":
                position = centre.copy()
            waypoints = [est.position, np.r_[est.position[:2], centre[2]], centre, centre]
            turn_segment = 2
            if self.level == 4 and np.linalg.norm(est.position[:2] - centre[:2]) < _AT_CENTRE_M:
                # already at the turn point: no (minimum-duration) move over to it
                waypoints = [est.position, centre, centre]
                turn_segment = 1
            if np.linalg.norm(position - centre) > 1e-3:
                waypoints.append(position)
        else:
            pivot = self._pivot() if self.cuboid_l4 and prim.kind == "goal" else None
            if pivot is not None:
                # a hinge far from the centre: first turned up about its far bottom edge,
                # which stays on the table, until it hangs at rest from the line; lifted
                # from there (lifted at once it swings up to 80 deg and slides in the grip)
                point, axis, angle, pivot_s = pivot
                start_p, start_r = pivoted(point, axis, angle, est.position, est.rotation)
                start_t = self.t + pivot_s
            else:
                start_p, start_r, start_t = est.position, est.rotation, self.t
            # lift off the table first, travel above it, then down to the goal height
            lift = max(start_p[2], position[2]) + _LIFT_M
            far = np.linalg.norm(position[:2] - start_p[:2]) > 0.01
            waypoints = [start_p]
            if far or self.cuboid_l4:
                waypoints += [np.r_[start_p[:2], lift], np.r_[position[:2], lift]]
            waypoints.append(position)
            if self.cuboid_l4 and prim.kind == "goal":
                # the cuboid turns up there, clear of the table (it swings from its hinge
                # as it comes off the table on the way up)
                turn_segment = 1
        self._ref = PoseReference(
            np.array(waypoints),
            start_r,
            rotation,
            start_t,
            self.gains.object_speed_mps,
            self.gains.rotation_speed_radps,
            turn_segment=turn_segment,
        )
        if pivot is not None:
            self._ref = PivotReference(
                point, axis, angle, est.position, est.rotation, self.t, pivot_s, self._ref
            )
        rest = float(np.abs(rotation[2]) @ self.ctrl.object_half_sizes)
        self._goal_on_table = (
            self.set_down
            and self.cuboid_reach
            and prim.kind == "goal"
            and position[2] <= rest + _ON_TABLE_M
        )
        self._setting_down = False
        self._hung.reset()
        self._off.reset()
        self._stuck.reset()
        self._last_touch_t = self.t
        self._held_since = None
        self._fallback_run = 0
        self._retry_run = 0
        self._nudge = None
        self._nudge_joins = False  # the nudge presses into its face and joins the grasp
        self._nudges = 0

    def _pivot(self) -> tuple[np.ndarray, np.ndarray, float, float] | None:
        """The cuboid at level 4, a goal hinge (:attr:`pivot`) that swings it more than
        :data:`_PIVOT_MIN_RAD` as it comes off the table: the turn that stands it up about
        its bottom edge on the far side from the line, to where it hangs at rest from the
        line. Returns (a point on that edge's line (3,) [m], the unit axis (3,), the angle
        [rad], the duration [s]), or None (no such hinge, or not resting on the table)."""
        if not self.pivot or self._hinge_plan is None or self.plan is not self._hinge_plan:
            return None
        est = self.estimator.estimate
        half = self.ctrl.object_half_sizes
        rotation = est.rotation
        rest = float(np.abs(rotation[2]) @ half)  # centre height resting on the table [m]
        if est.position[2] > rest + _PIVOT_REST_M:
            return None
        line = int(np.argmax(np.abs(self.plan.normals_local[0])))
        offset = self.plan.points_local.mean(axis=0)
        offset[line] = 0.0
        up = rotation @ offset  # centre to the line, world [m]
        axis = np.cross(up, np.array([0.0, 0.0, 1.0]))
        norm = float(np.linalg.norm(axis))
        angle = float(np.arctan2(norm, up[2]))
        if angle < _PIVOT_MIN_RAD or norm < 1e-9:
            return None
        axis /= norm
        # the box's corners in the plane across the axis: the lowest on the far side
        corners = (_CORNER_SIGNS * half) @ rotation.T  # from the centre, world [m]
        toward = up - (up @ axis) * axis
        toward[2] = 0.0
        low = corners[:, 2] < corners[:, 2].min() + 1e-3
        far = corners[low][int(np.argmin(corners[low] @ toward))]
        point = est.position + far - (far @ axis) * axis
        return point, axis, angle, max(0.5, 1.875 * angle / _PIVOT_RATE_RADPS)

    def _update_goal(self, _ctx=None) -> None:
        est = self.estimator.estimate
        reference = self._ref(self.t)
        # the swing is damped once hung at the goal (the reference done; on the way it comes
        # off the table and rolls, which the swing model does not know), but not once a
        # nudging tip comes onto a face (a stop the model does not know either)
        self.ctrl.swing_damping = (
            (self.cuboid_l4 or self.cuboid_reach)
            and self.swing_damping
            and self.estimator.camera_fresh
            and self._current_primitive().kind == "goal"
            and self._ref.done(self.t)
            and (self._nudge is None or not self._nudge.on_face)
        )
        # ... from the swing's rate about the line, which the fingertips do not see: the
        # camera's (the ideal camera at level 4, a sample every tick)
        self.estimator.swing_rate = self.ctrl.swing_damping
        f = list(self._holding)
        tips = est.position + self._tips_local @ est.rotation.T
        normals = self._normals_local @ est.rotation.T
        self.ctrl.set_grasp_references(
            self.t, est, reference, tips, normals, line_points=self.tips[f]
        )
        r = [k for k in self.plan.resting if k not in self._holding]
        if r:
            self.ctrl.set_free_targets(self.home_tips, fingers=r)
            if self.cuboid_l4 and self.nudge:
                self._update_nudge()
        # held: a fingertip sensor feels it and the camera sees it where the fingertips hold
        # it (fingertips that close on nothing touch each other): their centre less the
        # grasp's offset from the object's centre. A hinge near an end of the cuboid hangs
        # its centre ~29 mm below the tips' centre, and measured from that centre alone
        # (within _LOST_M) L4 goal 51 was "dropped" four times while both tips held it
        held_at = self.tips[f].mean(axis=0) - est.rotation @ self._tips_local.mean(axis=0)
        seen = np.linalg.norm(self._camera_position - held_at) < _LOST_M
        if seen and np.any(self.touch[f] > self.gains.touch_threshold_N * 0.5):
            self._last_touch_t = self.t
        if self.t - self._last_touch_t > self.drop_time_s:
            self.events.append(f"{self.t:.3f} s: object dropped")
            self.fsm.fail("object dropped (fingertip sensors lost the object)")
        elif self._stuck_off_goal():
            err_mm = 1e3 * self._stuck.start_m
            self.events.append(f"{self.t:.3f} s: stuck {err_mm:.0f} mm off the goal")
            self.fsm.fail("held off the goal with no progress")
        elif (self.cuboid_reach or self.cuboid_l4) and self.result is not None:
            # the cuboid: a QP with no solution (a finger riding over the top edge) ran the
            # fallback torques for over a second before the drop was detected: back to Reset
            # after _FALLBACK_TICKS ticks of it in a row
            self._fallback_run = self._fallback_run + 1 if self.result.fallback else 0
            joined = len(f) > len(self.plan.fingers)
            self._retry_run = self._retry_run + 1 if joined and self.result.retried else 0
            limit = self.joined_retry_limit_s
            if self._fallback_run >= _FALLBACK_TICKS and (self.joined_fallback_reset or not joined):
                self.events.append(f"{self.t:.3f} s: QP fallback in {self.state}")
                self.fsm.fail("no QP solution while holding the object")
            elif limit is not None and self._retry_run * self.ctrl.dt >= limit:
                self.events.append(f"{self.t:.3f} s: QP retried for {limit:g} s in {self.state}")
                self.fsm.fail("the grasp QP solved only with the regularised retry")

    def _hinge_error(self) -> tuple[float, np.ndarray, np.ndarray]:
        """Cuboid L4, two fingers: :func:`~wbc.trifinger.hinge.hinge_error` of the estimate."""
        return hinge_error(
            self.tips[list(self.plan.fingers)], self.estimator.estimate.rotation, self.goal_rotation
        )

    def _goal_error(self) -> float:
        """The orientation error to the goal [rad]."""
        est = self.estimator.estimate
        return float(np.linalg.norm(pin.log3(self.goal_rotation @ est.rotation.T)))

    def _nudge_contact(self, finger: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Cuboid L4: the first of :func:`~wbc.trifinger.hinge.nudge_candidates` that the
        resting ``finger`` reaches (contact and pre-push point, the object as obstacle):
        (tip centre (3,), outward normal (3,)) in the object frame, or None."""
        est = self.estimator.estimate
        err, d, mid = self._hinge_error()
        candidates = nudge_candidates(
            self.ctrl.object_half_sizes,
            self.ctrl.tip_radius,
            est.position,
            est.rotation,
            self.plan.normals_local,
            err,
            d,
            mid,
        )
        reach = self._reach_fn()
        for tip, n in candidates:
            tip_w = est.position + est.rotation @ tip
            points = np.array([tip_w, tip_w + NUDGE_CLEARANCE_M * (est.rotation @ n)])
            if reach is None or np.all(np.asarray(reach(finger, points)) <= 0.004):
                return tip, n
        return None

    def _update_nudge(self) -> None:
        """Cuboid L4, hung from a hinge at the goal: if it is more than NUDGE_RAD off the
        goal about the hinge line 0.5 s after its reference ended, the resting finger nudges
        it (:class:`~wbc.trifinger.hinge.Nudge`; free fingertip motion, the grasp QP of the
        two does not know it), then goes home if the nudge was given up. At most NUDGES
        times per grasp."""
        if self._current_primitive().kind != "goal" or len(self.plan.fingers) != 2:
            return
        k = self.plan.resting[0]
        est = self.estimator.estimate
        if self._nudge is None:
            over = self.t - (self._ref.t0 + self._ref.duration)
            if self._nudges >= NUDGES or over < 0.5:
                return
            hinge = self._hinge_error()
            err = hinge[0]
            if abs(err) < NUDGE_RAD:
                return
            self._nudges += 1
            contact = self._nudge_contact(k)
            if contact is None:
                self.events.append(f"{self.t:.3f} s: no reachable nudge contact")
                self._nudges = NUDGES
                return
            tip, n = contact
            gate = self.join_max_error_rad
            goal_err = self._goal_error()
            self._nudge_joins = self.three_finger_hold and (gate is None or goal_err < gate)
            self._nudge = Nudge.plan(
                tip,
                n,
                est.position,
                est.rotation,
                self.ctrl.object_half_sizes,
                hinge,
                self.gains.tip_speed_mps,
                goal_err,
                _ABOVE_M,
                press_m=_PRESS_M if self._nudge_joins else None,
                press_speed_mps=_PRESS_SPEED_MPS,
            )
            self.ctrl.tip_tasks[k].controller = PD(self.gains.tip_kp, self.gains.tip_kd, dim=3)
            self.events.append(f"{self.t:.3f} s: nudge {np.degrees(err):.0f} deg")
        nudge = self._nudge
        if (
            self._nudge_joins
            and nudge.pressing
            and self.touch[k] > _JOIN_TOUCH_SHARE * self.gains.touch_threshold_N
        ):
            self._hold_with(k, nudge.normal_local)
            return
        was_retracting = nudge.retracting
        target = nudge.update(self.t, self.tips[k], est.rotation, self._goal_error())
        if nudge.retracting and not was_retracting:
            self._nudges = NUDGES  # it turned (or slid) further off: no more nudges
            self.events.append(f"{self.t:.3f} s: nudge given up")
        if target is None:
            self._nudge = None  # off the face: home (the resting finger's target)
            g = self.gains
            self.ctrl.tip_tasks[k].controller = PD(g.hold_kp, g.hold_kd, dim=3)
            return
        p, v, a = target
        targets, vel, acc = self.home_tips.copy(), np.zeros((3, 3)), np.zeros((3, 3))
        targets[k], vel[k], acc[k] = p, v, a
        self.ctrl.set_free_targets(targets, vel, acc, fingers=[k])

    def _hold_with(self, k: int, normal_local: np.ndarray) -> None:
        """Cuboid L4, a nudging fingertip ``k`` has touched its face (outward normal
        ``normal_local``, object frame): its contact joins the grasp QP (friction cone,
        minimum normal force, the object wrench through the grasp matrix of three contacts),
        so the orientation is controlled about the hinge line too, to the end."""
        est = self.estimator.estimate
        self._holding = self._holding + (k,)
        self._nudge = None
        self._tips_local = np.vstack(
            [self._tips_local, (self.tips[k] - est.position) @ est.rotation]
        )
        self._normals_local = np.vstack([self._normals_local, normal_local])
        self.estimator.set_grasp(self._holding, self.tips, self.t)
        self.ctrl.add_finger(k, est.rotation @ normal_local)
        self.events.append(f"{self.t:.3f} s: finger {k} joins the grasp")

    def _stuck_off_goal(self) -> bool:
        """:attr:`stuck_retry`: in Goal, the goal primitive's reference done and the object
        held more than _STUCK_M from its goal without coming _STUCK_PROGRESS_M nearer for
        _STUCK_S."""
        if not self.stuck_retry:
            return False
        prim = self._current_primitive()
        if not (
            self.state == "goal"
            and prim.kind == "goal"
            and not prim.place
            and self._ref.done(self.t)
        ):
            self._stuck.reset()
            return False
        err = float(np.linalg.norm(self.estimator.estimate.position - prim.position))
        return self._stuck(self.t, err)

    def _hung_over_goal(self) -> bool:
        """Cuboid, levels 1-3 (:attr:`set_down`): the reference at a goal on the table, the
        object within _SET_DOWN_XY_M of it and _SET_DOWN_Z_M or more above it, for
        _SET_DOWN_WAIT_S."""
        if not (self._goal_on_table and self._ref.done(self.t)):
            return False
        err = self.estimator.estimate.position - np.asarray(self.goal.position, dtype=float)
        hung = float(np.linalg.norm(err[:2])) < _SET_DOWN_XY_M and err[2] > _SET_DOWN_Z_M
        return self._hung(self.t, hung)

    def _set_down_done(self, _ctx=None) -> bool:
        return self._setting_down and self._placed()

    def _off_goal(self, _ctx=None) -> bool:
        """State rest: the way home as in Reset; True once the camera has seen the object
        more than _REST_OFF_M from the goal for _REST_OFF_S."""
        self._reset_done()  # the retreat from the faces, then home
        err = self.estimator.estimate.position - np.asarray(self.goal.position, dtype=float)
        return self._off(self.t, bool(np.linalg.norm(err) > _REST_OFF_M))

    def _primitive_done(self, _ctx=None) -> bool:
        if self._current_primitive().place and self._endgame():
            self._hold_to_end()  # under way or just begun: held from now on
            return False
        return self._primitive_over()

    def _endgame(self) -> bool:
        """Cuboid L4: within :attr:`endgame_s` of the episode's end (:attr:`episode_end_s`)."""
        if not self.cuboid_l4 or self.endgame_s is None or self.episode_end_s is None:
            return False
        return self.t > self.episode_end_s - self.endgame_s

    def _hold_to_end(self) -> None:
        """A placed primitive in the endgame (:meth:`_endgame`): instead of going on to
        Place, the grasp carries the object to the goal position in the orientation it has
        now and holds it there to the end (a ``"hold"`` primitive: no nudge, no swing
        damping, never done)."""
        est = self.estimator.estimate
        goal = np.asarray(self.goal.position, dtype=float)
        self.primitives = [Primitive("hold", goal, est.rotation, None, False)]
        self._ref = PoseReference(
            np.array([est.position, goal]),
            est.rotation,
            est.rotation,
            self.t,
            self.gains.object_speed_mps,
            self.gains.rotation_speed_radps,
        )
        self.events.append(f"{self.t:.3f} s: held to the end (no time for a regrasp)")

    def _primitive_over(self) -> bool:
        # a placed primitive (flip or yaw step) ends as soon as the object is within
        # _TURN_DONE_RAD of its orientation (in the plant the object can turn ahead of the
        # reference; holding on would carry it past), or on a timeout
        prim = self._current_primitive()
        if not prim.place:
            if self._hung_over_goal():
                self._setting_down = True
                return True
            return False
        est = self.estimator.estimate
        err = np.linalg.norm(pin.log3(prim.rotation @ est.rotation.T))
        if prim.kind in ("carry", "centre"):  # the whole reference, then within _CARRY_DONE_M
            pos_err = float(np.linalg.norm(prim.position - est.position))
            if self._ref.done(self.t) and pos_err < _CARRY_DONE_M:
                return True
        elif prim.kind == "turn":  # a regrasp turn: the whole reference, then near enough
            if self._ref.done(self.t) and err < _REGRASP_DONE_RAD:
                return True
            if self.level == 4 and self._ref.done(self.t):
                # holding on at the end loosens the grasp (the cube slips): put it down soon
                over = self.fsm.time_in_state(self.t) - self._ref.duration
                return over > _REGRASP_WAIT_S
        elif err < _TURN_DONE_RAD:
            return True
        return self.fsm.time_in_state(self.t) > self._ref.duration + 2.0

    def _enter_place(self, _ctx=None) -> None:
        est = self.estimator.estimate
        prim = self._current_primitive()
        # put it down with the face that is up now (snap to the nearest face-up orientation)
        down = est.position.copy()
        rotation = prim.rotation
        if self._setting_down:
            # the cuboid hung over its goal on the table: down to resting height, as it is
            # turned (let go there, it falls flat from the edge it stands on)
            rotation = est.rotation
            half_z = float(np.abs(level_rotation(est.rotation)[2]) @ self.ctrl.object_half_sizes)
            down[2] = half_z
        elif self.level == 4 and not self.cuboid_l4:
            # level 4: onto the table, the target a little inside it (the object ends resting
            # flat on its face, pressed down, instead of hanging a few mm above the table on a
            # corner: let go there, it lands on an edge and rolls onto the next face)
            rotation = level_rotation(est.rotation)
            half_z = float(np.abs(rotation[2]) @ self.ctrl.object_half_sizes)
            down[2] = half_z - _PLACE_PRESS_M
        else:
            # (the cuboid at level 4 too: pressed down, hung from a hinge, it turns about the
            # hinge; let go 2 mm above the table, it falls onto the face nearest to down)
            half_z = float(np.abs(est.rotation[2]) @ self.ctrl.object_half_sizes)
            down[2] = half_z + 0.002
        self._place_rest_m = half_z
        if self.cuboid_l4 and prim.kind == "turn":
            self._rolls += 1
        self._resting_since = None
        self._ref = PoseReference(
            np.array([est.position, down]),
            est.rotation,
            rotation,
            self.t,
            self.gains.object_speed_mps,
            self.gains.rotation_speed_radps,
        )

    def _placed(self, _ctx=None) -> bool:
        if self._current_primitive().kind == "flip" and self.release_flips:
            # let go at once: lowering it on a hinge of two fingers lets it turn on
            return True
        if self.level == 4 and not self.cuboid_l4:
            return self._resting()
        if not self._ref.done(self.t):
            return False
        if isinstance(self._ref, PivotReference):
            return True  # tipped onto its face (Place's own reference is a PoseReference)
        tip = self._roll_tip() if self.roll_tip and self.cuboid_l4 else None
        if tip is not None:
            self._ref = tip
            self.events.append(f"{self.t:.3f} s: roll tipped {np.degrees(tip.angle):.0f} deg")
            return False
        return self.fsm.time_in_state(self.t) > self._ref.duration + 0.3

    def _roll_tip(self) -> PivotReference | None:
        """Cuboid L4, a roll lowered to the table (:attr:`roll_tip`): if it hangs between
        _ROLL_TIP_RAD and _ROLL_TIP_MAX_RAD off its set-down orientation about its long axis,
        the turn by that angle about its lowest long edge, pressed _ROLL_TIP_PRESS_M into
        the table, that lays it on the face it should come to; the centre then goes
        _PLACE_PRESS_M / 2 further down. None if it hangs nearer (let go, it falls onto that
        face), or no edge turns it so without a corner going more than _ROLL_TIP_SINK_M
        below it."""
        prim = self._current_primitive()
        if prim.kind != "turn":
            return None
        est = self.estimator.estimate
        half = self.ctrl.object_half_sizes
        axis = est.rotation[:, int(np.argmax(half))]
        angle = float(pin.log3(prim.rotation @ est.rotation.T) @ axis)
        if not _ROLL_TIP_RAD < abs(angle) < _ROLL_TIP_MAX_RAD:
            return None
        corners = (_CORNER_SIGNS * half) @ est.rotation.T  # from the centre, world [m]
        turn = pin.exp3(axis * angle)
        for k in np.argsort(corners[:, 2]):
            point = est.position + corners[k]
            # the turn about the edge pressed _ROLL_TIP_PRESS_M into the table: the
            # reference shifted down so that the edge is there
            start = est.position - [0.0, 0.0, point[2] + _ROLL_TIP_PRESS_M]
            point[2] = -_ROLL_TIP_PRESS_M
            turned = (corners - corners[k]) @ turn.T  # from that corner, turned
            if np.min(turned[:, 2]) < -_ROLL_TIP_SINK_M:
                continue  # this edge would turn the box into the table
            end_p, end_r = pivoted(point, axis, angle, start, est.rotation)
            duration = max(0.5, 1.875 * abs(angle) / _PIVOT_RATE_RADPS)
            then = PoseReference(
                np.array([end_p, end_p - [0.0, 0.0, 0.5 * _PLACE_PRESS_M]]),
                end_r,
                end_r,
                self.t + duration,
                self.gains.object_speed_mps,
                self.gains.rotation_speed_radps,
            )
            return PivotReference(point, axis, angle, start, est.rotation, self.t, duration, then)
        return None

    def _resting(self) -> bool:
        """Level 4 Place: the object rests flat on the table (centre within _REST_TOL_M of
        its resting height, tilt below _REST_TILT_RAD) for 0.1 s after the reference, or the
        reference ended _REST_WAIT_S ago."""
        if not self._ref.done(self.t):
            return False
        est = self.estimator.estimate
        tilt = float(np.arccos(np.clip(np.max(np.abs(est.rotation[2])), -1.0, 1.0)))
        flat = est.position[2] < self._place_rest_m + _REST_TOL_M and tilt < _REST_TILT_RAD
        if not flat:
            self._resting_since = None
        elif self._resting_since is None:
            self._resting_since = self.t
        if self._resting_since is not None and self.t - self._resting_since >= 0.1:
            return True
        return self.fsm.time_in_state(self.t) > self._ref.duration + _REST_WAIT_S
