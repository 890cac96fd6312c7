"""An object pose tracker as the TriFinger's cameras give it: sampled, late and noisy.

The real TriFinger object tracker delivers the cube pose at about 10 Hz, about 90 ms late,
with about 2 mm / 2 degrees of noise (:data:`TRIFINGER_CAMERA`). :class:`ObjectPoseCamera`
models that on top of a :class:`~wbc.plant.MujocoPlant`:

* at each sample time ``t0 + k / rate_hz`` (checked when :meth:`ObjectPoseCamera.observe` is
  called, so call it every control tick) it captures the true pose, adds noise, and stamps it
  with the capture time;
* a capture is delivered ``delay_s`` after its stamp; :meth:`observe` returns the newest
  delivered capture and holds it until the next one arrives;
* at the first call the camera is primed with the current pose stamped ``t0 - delay_s``, as
  if the object had been at rest there before the start, so there is always an observation.
"""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from .errors import InvalidInput

if TYPE_CHECKING:  # pragma: no cover
    from .plant import MujocoPlant

__all__ = ["ObjectPoseCamera", "TRIFINGER_CAMERA"]

#: the real TriFinger tracker: rate [Hz], delay [s], noise [m], [rad]
TRIFINGER_CAMERA = {
    "rate_hz": 10.0,
    "delay_s": 0.09,
    "noise_position_m": 0.002,
    "noise_rotation_rad": math.radians(2.0),
}

_EPS_S = 1e-9


def _quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of two wxyz quaternions."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def _quat_exp(rotation_vector: np.ndarray) -> np.ndarray:
    """Unit wxyz quaternion of a rotation vector [rad]."""
    angle = float(np.linalg.norm(rotation_vector))
    if angle < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0])
    axis = rotation_vector / angle
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


class ObjectPoseCamera:
    """Sampled, delayed, noisy observations of a free object's pose.

    Args:
        plant: the plant whose object is observed.
        role: object role (a key of ``plant.scene.objects``).
        rate_hz: sampling rate [Hz]; ``None`` samples at every call.
        delay_s: delivery delay [s] after capture.
        noise_position_m: standard deviation of the position noise per axis [m].
        noise_rotation_rad: standard deviation of the rotation noise per axis [rad]
            (a random rotation vector applied in the object frame).
        seed: seed of the noise generator.

    Example:
        ``ObjectPoseCamera(plant, "object", **TRIFINGER_CAMERA)``.
    """

    def __init__(
        self,
        plant: MujocoPlant,
        role: str,
        *,
        rate_hz: float | None = None,
        delay_s: float = 0.0,
        noise_position_m: float = 0.0,
        noise_rotation_rad: float = 0.0,
        seed: int = 0,
    ):
        plant.object_pose(role)  # raises InvalidInput listing the roles
        if rate_hz is not None and not (np.isfinite(rate_hz) and rate_hz > 0):
            raise InvalidInput(f"rate_hz must be > 0 or None, got {rate_hz!r}")
        for name, value in [
            ("delay_s", delay_s),
            ("noise_position_m", noise_position_m),
            ("noise_rotation_rad", noise_rotation_rad),
        ]:
            if not (np.isfinite(value) and value >= 0):
                raise InvalidInput(f"{name} must be finite and >= 0, got {value!r}")
        self.plant = plant
        self.role = role
        self.period_s = None if rate_hz is None else 1.0 / float(rate_hz)
        self.delay_s = float(delay_s)
        self.noise_position_m = float(noise_position_m)
        self.noise_rotation_rad = float(noise_rotation_rad)
        self._rng = np.random.default_rng(seed)
        self.reset()

    def reset(self) -> None:
        """Forget all captures; the next :meth:`observe` primes the camera again."""
        self._t0: float | None = None
        self._last_sample = -1
        self._last_t = -math.inf
        self._pending: deque[tuple[np.ndarray, np.ndarray, float]] = deque()
        self._latest: tuple[np.ndarray, np.ndarray, float] | None = None

    def _capture(self, stamp: float) -> tuple[np.ndarray, np.ndarray, float]:
        position, quat = self.plant.object_pose(self.role)
        if self.noise_position_m > 0:
            position = position + self._rng.normal(0.0, self.noise_position_m, 3)
        if self.noise_rotation_rad > 0:
            delta = _quat_exp(self._rng.normal(0.0, self.noise_rotation_rad, 3))
            quat = _quat_multiply(quat, delta)
            quat /= np.linalg.norm(quat)
        return position, quat, stamp

    def observe(self, t: float | None = None) -> tuple[np.ndarray, np.ndarray, float]:
        """The newest delivered observation at time ``t`` [s] (default: ``plant.t``).

        Returns:
            position (3,) [m], quaternion (4,) wxyz, and the capture time ``stamp_t`` [s].

        Raises:
            InvalidInput: ``t`` is not finite or goes back in time.
        """
        t = self.plant.t if t is None else float(t)
        if not np.isfinite(t) or t < self._last_t - _EPS_S:
            raise InvalidInput(f"observe(t={t!r}): t must be finite and not before {self._last_t}")
        self._last_t = t
        if self._t0 is None:
            self._t0 = t
            self._latest = self._capture(t - self.delay_s)
        if self.period_s is None:
            self._pending.append(self._capture(t))
        else:
            k = math.floor((t - self._t0) / self.period_s + 1e-6)
            if k > self._last_sample:
                self._last_sample = k
                self._pending.append(self._capture(t))
        while self._pending and self._pending[0][2] + self.delay_s <= t + _EPS_S:
            self._latest = self._pending.popleft()
        position, quat, stamp = self._latest  # type: ignore[misc]  # primed above
        return position.copy(), quat.copy(), stamp
