"""Object state estimate from the camera and, while grasped, from the fingertips.

The camera gives the pose at 10 Hz, 90 ms late, noisy. While the object is held, it moves with
the fingertips, which the controller knows at every tick from the joint encoders. The estimate is
then ``fingertip frame (now) ∘ offset``, where the offset between the fingertip frame and the
object is learnt from the camera: each new camera sample is compared with the fingertip frame
*at the sample's capture time* (a short history is kept), and the offset moves towards it by
``filter_gain``. Velocities come from the fingertip velocities (a rigid-body fit).

Fingertip frame: origin at the mean of the fingertips in contact; with three contacts its axes
come from the contact triangle. With two, by default the orientation is the camera's (low-pass
filtered). With ``line_frame`` the frame's first axis is the line through the two tips (its
other axes carried along by the smallest turn that follows the line from one tick to the next):
the estimate turns with the tips at once. The turn about that line, which two fingertips do
not see, comes from the camera through the learnt orientation offset, but only from samples at
most ``roll_max_age_s`` old; older samples leave it as it was (from the start of the grasp).
The object swings about that line between two fingertips (the cuboid hung 7 mm below it: a
~0.6 s period), and a turn 90 ms late, filtered over ~0.7 s and fed back through the offset of
the object's centre from the line, drove the swing until the object was thrown (cuboid, level
3 goal 14 with the noisy camera: 0.351 with the delayed camera's turn, 0.0018 without; that
one goal no longer shows it at session 31's code, 0.0038 with the camera's turn). With a
camera that sees the current pose (the ideal one) the turn is learnt: kept as at the grasp, it
put level 2 at 0.0019 instead of 0.0008. The position offset is learnt from every sample.

Free object (not grasped): the camera pose, low-pass filtered (the object is at rest), zero
velocity. With an ideal camera (no noise, no delay, a sample every tick) and ``filter_gain = 1``
the estimate is the true pose.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from wbc.errors import InvalidInput

from .controller import cross
from .primitives import shortest_turn

__all__ = ["ObjectEstimate", "ObjectEstimator"]


@dataclass
class ObjectEstimate:
    """Position (3,) [m], rotation (3, 3), velocity (3,) [m/s], angular velocity (3,) [rad/s]."""

    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray


def _quat_to_rotation(quat_wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = quat_wxyz
    return pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()


def _triangle_frame(tips: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of a frame attached to three points."""
    a = tips[1] - tips[0]
    a /= np.linalg.norm(a)
    n = np.cross(a, tips[2] - tips[0])
    n /= np.linalg.norm(n)
    return np.column_stack([a, np.cross(n, a), n])


def _blend_rotation(r_old: np.ndarray, r_new: np.ndarray, gain: float) -> np.ndarray:
    return r_old @ pin.exp3(gain * pin.log3(r_old.T @ r_new))


class ObjectEstimator:
    """Fuse camera samples with fingertip kinematics.

    Args:
        filter_gain: in (0, 1]: how far each new camera sample moves the estimate.
        history_s: how long fingertip frames are kept for delayed samples [s].
        line_frame: with two contacts, the orientation follows the line through the tips
            (see the module notes); False: it is the filtered camera's.
        roll_max_age_s: with ``line_frame``, camera samples older than this [s] (now minus
            the capture time) do not correct the turn about the line; with ``swing_rate``,
            nor give its rate.
        swing_rate: with two contacts, the angular velocity about the line through the tips
            (the object's swing between them, which the tips do not see) is the camera's:
            the turn about the line between two successive samples, each at most
            ``roll_max_age_s`` old and at most ``swing_rate_max_dt_s`` apart, over their
            interval; zero without such samples. False: zero.
        swing_rate_max_dt_s: see ``swing_rate`` [s].
    """

    def __init__(
        self,
        filter_gain: float = 1.0,
        history_s: float = 0.5,
        *,
        line_frame: bool = False,
        roll_max_age_s: float = 0.02,
        swing_rate: bool = False,
        swing_rate_max_dt_s: float = 0.005,
    ):
        if not (0.0 < filter_gain <= 1.0):
            raise InvalidInput(f"filter_gain must be in (0, 1], got {filter_gain!r}")
        if not (roll_max_age_s >= 0.0):
            raise InvalidInput(f"roll_max_age_s must be >= 0 [s], got {roll_max_age_s!r}")
        if not (swing_rate_max_dt_s > 0.0):
            raise InvalidInput(f"swing_rate_max_dt_s must be > 0 [s], got {swing_rate_max_dt_s!r}")
        self.filter_gain = float(filter_gain)
        self.history_s = float(history_s)
        self.line_frame = bool(line_frame)
        self.roll_max_age_s = float(roll_max_age_s)
        self.swing_rate = bool(swing_rate)
        self.swing_rate_max_dt_s = float(swing_rate_max_dt_s)
        self.reset()

    def reset(self) -> None:
        self._stamp = -np.inf
        self._t = -np.inf  # the time of the last update [s]
        self._history: deque[tuple[float, np.ndarray, np.ndarray]] = deque()
        self._fingers: tuple[int, ...] = ()
        self._free_p: np.ndarray | None = None
        self._free_R = np.eye(3)
        self._off_p = np.zeros(3)
        self._off_R = np.eye(3)
        self._line_R = np.eye(3)
        self._last_sample: tuple[float, np.ndarray] | None = None  # (stamp [s], rotation)
        self._swing_w = np.zeros(3)  # the camera's angular velocity [rad/s] ...
        self._swing_t = -np.inf  # ... from the sample of this stamp [s]
        self.estimate = ObjectEstimate(np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3))

    def _tip_frame(self, tips: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        centre = tips.mean(axis=0)
        if len(tips) == 3:
            return centre, _triangle_frame(tips)
        if len(tips) == 2 and self.line_frame:
            d = tips[1] - tips[0]
            d = d / np.linalg.norm(d)
            self._line_R = shortest_turn(self._line_R[:, 0], d) @ self._line_R
            return centre, self._line_R.copy()
        return centre, self._free_R

    def set_grasp(self, fingers: tuple[int, ...], tips: np.ndarray, t: float) -> None:
        """Start (or end, with ``()``) a grasp with the fingertips (3, 3) [m] at time t [s]."""
        self._fingers = tuple(fingers)
        self._history.clear()
        if len(fingers) == 2 and self.line_frame:
            # the line frame starts as the estimate's orientation turned onto the line
            d = tips[fingers[1]] - tips[fingers[0]]
            d = d / np.linalg.norm(d)
            r = self.estimate.rotation
            k = int(np.argmax(np.abs(r.T @ d)))  # the object axis closest to the line
            frame = np.roll(r, -k, axis=1)  # that axis first (a right-handed frame still)
            if frame[:, 0] @ d < 0.0:
                frame[:, :2] *= -1.0  # turned half a turn about its third axis
            self._line_R = shortest_turn(frame[:, 0], d) @ frame
        if fingers:
            centre, rot = self._tip_frame(tips[list(fingers)])
            est = self.estimate
            self._off_p = rot.T @ (est.position - centre)
            self._off_R = rot.T @ est.rotation
            self._history.append((t, centre, rot))

    @property
    def grasped(self) -> bool:
        return bool(self._fingers)

    @property
    def camera_fresh(self) -> bool:
        """The last camera sample is at most ``roll_max_age_s`` old (now minus its capture
        time, as of the last :meth:`update`): fresh enough to see the turn about the line
        between two fingertips."""
        return self._t - self._stamp <= self.roll_max_age_s

    def update(
        self,
        t: float,
        camera: tuple[np.ndarray, np.ndarray, float],
        tips: np.ndarray,
        tip_velocities: np.ndarray,
    ) -> ObjectEstimate:
        """The estimate at time ``t`` [s] from the camera output ``(position, quat wxyz, stamp)``
        and the fingertip positions (3, 3) [m] and velocities (3, 3) [m/s]."""
        p_cam, q_cam, stamp = camera
        self._t = float(t)
        new = stamp > self._stamp
        k = self.filter_gain
        if new:
            r_cam = _quat_to_rotation(q_cam)
            last = self._last_sample
            if (
                self.swing_rate
                and last is not None
                and t - stamp <= self.roll_max_age_s
                and stamp - last[0] <= self.swing_rate_max_dt_s
            ):
                self._swing_w = pin.log3(r_cam @ last[1].T) / (stamp - last[0])
                self._swing_t = stamp
            self._last_sample = (stamp, r_cam)
            self._stamp = stamp
            if self._free_p is None:
                self._free_p, self._free_R = p_cam.copy(), r_cam
            else:
                self._free_p = self._free_p + k * (p_cam - self._free_p)
                self._free_R = _blend_rotation(self._free_R, r_cam, k)
        if not self._fingers:
            self.estimate = ObjectEstimate(
                self._free_p.copy(), self._free_R.copy(), np.zeros(3), np.zeros(3)
            )
            return self.estimate
        f = list(self._fingers)
        centre, rot = self._tip_frame(tips[f])
        self._history.append((t, centre, rot))
        while self._history and self._history[0][0] < t - self.history_s:
            self._history.popleft()
        if new:
            _, c_then, r_then = self._at(stamp)
            off_p = r_then.T @ (p_cam - c_then)
            self._off_p = self._off_p + k * (off_p - self._off_p)
            # two tips do not see the turn about their line: only fresh samples correct it
            if self._tips_turn(len(f)) and (len(f) == 3 or t - stamp <= self.roll_max_age_s):
                self._off_R = _blend_rotation(self._off_R, r_then.T @ _quat_to_rotation(q_cam), k)
        position = centre + rot @ self._off_p
        rotation = rot @ self._off_R if self._tips_turn(len(f)) else self._free_R
        v_tips = tip_velocities[f]
        v_mean = v_tips.mean(axis=0)
        omega = np.zeros(3)
        if len(f) == 3:
            r = tips[f] - centre
            # v_i − v̄ = ω × r_i = −[r_i]× ω, least squares
            A = np.concatenate([_neg_skew(ri) for ri in r])
            omega = np.linalg.lstsq(A, (v_tips - v_mean).reshape(-1), rcond=None)[0]
        elif len(f) == 2:
            # v_1 − v_0 = ω × d gives ω across the line d between the tips (minimum norm);
            # the turn about that line (the object swinging between the fingers) is not
            # seen, unless a fresh camera gives it (swing_rate)
            d = tips[f[1]] - tips[f[0]]
            omega = cross(d, v_tips[1] - v_tips[0]) / float(d @ d)
            if self.swing_rate and t - self._swing_t <= self.roll_max_age_s:
                omega = omega + (self._swing_w @ d) / float(d @ d) * d
        velocity = v_mean + cross(omega, position - centre)
        self.estimate = ObjectEstimate(position, rotation, velocity, omega)
        return self.estimate

    def _tips_turn(self, n: int) -> bool:
        """The fingertip frame of ``n`` contacts carries the orientation (else the camera)."""
        return n == 3 or (n == 2 and self.line_frame)

    def _at(self, stamp: float):
        """The history entry closest to ``stamp`` (newest first: the usual case is recent)."""
        best = self._history[-1]
        for entry in reversed(self._history):
            if abs(entry[0] - stamp) > abs(best[0] - stamp):
                break
            best = entry
        return best


def _neg_skew(r: np.ndarray) -> np.ndarray:
    return -np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
