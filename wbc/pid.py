r"""PID task controller with error clipping and a clipped (anti-windup) integral.

The law, per axis:

.. math::

    r = r_{ff} + k_p\,e_c + k_i\,e_I + k_d\,\dot e, \qquad
    e_c = \mathrm{clip}(e, -e_{max}, e_{max}), \qquad
    e_I = \mathrm{clip}\Big(\int e_c\,dt,\; -I_{max}, I_{max}\Big)

The units of the gains follow the reference the task wants: for an acceleration reference
``kp`` is [1/s²], ``ki`` [1/s³], ``kd`` [1/s]; for a wrench reference (the Panda insertion
system) ``kp`` is [N/m] / [N·m/rad], ``ki`` [N/(m·s)] / [N·m/(rad·s)], ``kd`` [N·s/m] /
[N·m·s/rad]. :class:`ClippedIntegral` is the integral state, shared with
:class:`wbc.impedance.CartesianImpedance`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .control import as_gain
from .errors import InvalidInput, InvalidShape

__all__ = [
    "PID",
    "ClippedIntegral",
    "GainLimits",
    "PANDA_INSERTION_LIMITS",
    "as_limit",
    "bounded_gain",
]


def as_limit(value: float | np.ndarray, dim: int, name: str) -> np.ndarray:
    """A positive per-axis limit vector (dim,) from a scalar or an array; ``inf`` means no limit.

    Raises :class:`InvalidInput` for NaN, zero or negative entries and :class:`InvalidShape`
    for a wrong length.
    """
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(dim, float(arr))
    if arr.shape != (dim,):
        raise InvalidShape(name, arr.shape, (dim,))
    if np.any(np.isnan(arr)) or np.any(arr <= 0.0):
        raise InvalidInput(f"{name} must be > 0 (inf for no limit), got {arr}")
    return arr


def _as_bound(value: float | np.ndarray | None, dim: int, name: str):
    """A validated gain bound: None, a float, or a (dim,) array (all > 0, inf allowed)."""
    if value is None:
        return None
    arr = as_limit(value, dim, name)
    return float(arr[0]) if np.ndim(value) == 0 else arr


def bounded_gain(
    value: float | np.ndarray, dim: int, name: str, maximum: float | np.ndarray | None
) -> np.ndarray:
    """:func:`wbc.control.as_gain` with a scalar or per-axis (dim,) upper bound.

    Raises:
        InvalidInput: negative, non-finite or above ``maximum`` (never clipped).
        InvalidShape: wrong length.
    """
    arr = as_gain(value, dim, name)
    if maximum is not None and np.any(arr > maximum):
        raise InvalidInput(f"{name} must be <= {maximum}, got {arr}")
    return arr


def _as_vector(value, dim: int, name: str) -> np.ndarray:
    """A finite (dim,) float array; raises InvalidShape / InvalidInput otherwise."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (dim,):
        raise InvalidShape(name, arr.shape, (dim,))
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(f"{name} has non-finite entries: {arr}")
    return arr


class ClippedIntegral:
    r"""The integral of an error over time, clipped per axis (anti-windup).

    Each :meth:`update` adds ``e · dt`` with ``dt = t − t_prev`` (rectangle rule with the
    current error), then clips to ``±limit``. The first update after :meth:`reset`
    integrates nothing, it only records ``t``.

    Args:
        dim: number of axes.
        limit: per-axis bound on the integral [error unit · s] (scalar or (dim,));
            None for no bound.
    """

    def __init__(self, dim: int, limit: float | np.ndarray | None = None):
        self.dim = dim
        self.limit = None if limit is None else as_limit(limit, dim, "integral_limit")
        self._value = np.zeros(dim)
        self._t_prev: float | None = None

    @property
    def value(self) -> np.ndarray:
        """The integral (dim,) [error unit · s] (a copy)."""
        return self._value.copy()

    def reset(self) -> None:
        """Zero the integral and forget the previous time."""
        self._value[:] = 0.0
        self._t_prev = None

    def update(self, t: float, error: np.ndarray) -> np.ndarray:
        """Integrate ``error`` (dim,) up to time ``t`` [s] and return the integral (dim,).

        The returned array is the internal state: read it, don't keep or modify it.

        Raises:
            InvalidInput: ``t`` is not finite or is before the previous call's time.
        """
        t = float(t)
        if not np.isfinite(t):
            raise InvalidInput(f"t must be finite, got {t}")
        if self._t_prev is not None:
            dt = t - self._t_prev
            if dt < 0.0:
                raise InvalidInput(
                    f"t={t} s is before the previous call's t={self._t_prev} s; "
                    "time must not go backwards (call reset() if the clock restarts)"
                )
            self._value += error * dt
            if self.limit is not None:
                np.clip(self._value, -self.limit, self.limit, out=self._value)
        self._t_prev = t
        return self._value

    def rescale(self, factor: np.ndarray) -> None:
        """Multiply the integral by ``factor`` (dim,) per axis, then clip to the limit."""
        self._value *= factor
        if self.limit is not None:
            np.clip(self._value, -self.limit, self.limit, out=self._value)


class GainLimits(NamedTuple):
    """Per-axis gain and error bounds of one system (arrays of length ``dim``)."""

    kp_max: np.ndarray
    ki_max: np.ndarray
    error_limit: np.ndarray


#: Limits of the Panda peg-in-hole system, 6-D wrench output, axes ``[x, y, z, rx, ry, rz]``:
#: ``K_P ≤ 1000 N/m`` (translation) and ``≤ 50 N·m/rad`` (rotation);
#: ``K_I ≤ 10 N/(m·s)`` and ``≤ 5 N·m/(rad·s)``; error clipped to 5 cm per translational axis
#: (rotation not clipped).
PANDA_INSERTION_LIMITS = GainLimits(
    kp_max=np.array([1000.0, 1000.0, 1000.0, 50.0, 50.0, 50.0]),
    ki_max=np.array([10.0, 10.0, 10.0, 5.0, 5.0, 5.0]),
    error_limit=np.array([0.05, 0.05, 0.05, np.inf, np.inf, np.inf]),
)


class PID:
    r"""PID controller ``r = ff + kp e_c + ki e_I + kd ė`` (see the module docstring).

    Args:
        kp: proportional gain(s), scalar or (dim,).
        ki: integral gain(s), scalar or (dim,).
        kd: derivative gain(s), scalar or (dim,); default ``2 sqrt(kp)`` (critical damping
            of a unit mass).
        dim: task dimension k.
        integral_limit: per-axis bound on ``e_I`` [error unit · s]; None for no bound.
        error_limit: per-axis bound on the error before the P and I terms [error unit];
            None (or inf on an axis) for no clipping. The rate ``ė`` is not clipped.
        kp_max, ki_max, kd_max: upper bounds on the gains (scalar or (dim,)); a gain above its
            bound raises, it is never clipped.

    Raises:
        InvalidInput: a gain is negative, non-finite or above its bound; a limit is <= 0.
        InvalidShape: a per-axis value has the wrong length.

    Gains can be changed at run time with :meth:`set_gains`. The integral term stays
    ``ki e_I``; when ``ki`` changes, ``e_I`` is rescaled by ``ki_old / ki_new`` so that the
    output does not jump (bumpless transfer). Two exceptions: a new ``ki = 0`` removes the
    term (and zeroes ``e_I``), and a rescaled ``e_I`` beyond ``integral_limit`` is clipped, so
    the term is capped at ``ki_new · integral_limit``.
    """

    def __init__(
        self,
        kp: float | np.ndarray,
        ki: float | np.ndarray = 0.0,
        kd: float | np.ndarray | None = None,
        *,
        dim: int,
        integral_limit: float | np.ndarray | None = None,
        error_limit: float | np.ndarray | None = None,
        kp_max: float | np.ndarray | None = None,
        ki_max: float | np.ndarray | None = None,
        kd_max: float | np.ndarray | None = None,
    ):
        if not isinstance(dim, int | np.integer) or dim < 1:
            raise InvalidInput(f"dim must be a positive integer, got {dim!r}")
        self.dim = int(dim)
        self.kp_max = _as_bound(kp_max, self.dim, "kp_max")
        self.ki_max = _as_bound(ki_max, self.dim, "ki_max")
        self.kd_max = _as_bound(kd_max, self.dim, "kd_max")
        self.kp = bounded_gain(kp, self.dim, "kp", self.kp_max)
        self.ki = bounded_gain(ki, self.dim, "ki", self.ki_max)
        kd = 2.0 * np.sqrt(self.kp) if kd is None else kd
        self.kd = bounded_gain(kd, self.dim, "kd", self.kd_max)
        self.error_limit = (
            None if error_limit is None else as_limit(error_limit, dim, "error_limit")
        )
        self._integral = ClippedIntegral(self.dim, integral_limit)

    @classmethod
    def panda_insertion(
        cls,
        kp: float | np.ndarray,
        ki: float | np.ndarray = 0.0,
        kd: float | np.ndarray | None = None,
        *,
        integral_limit: float | np.ndarray | None = None,
    ) -> PID:
        """A 6-D wrench PID with the Panda insertion limits (:data:`PANDA_INSERTION_LIMITS`).

        Args:
            kp: [N/m] on x, y, z and [N·m/rad] on rx, ry, rz (≤ 1000 and ≤ 50).
            ki: [N/(m·s)] and [N·m/(rad·s)] (≤ 10 and ≤ 5).
            kd: [N·s/m] and [N·m·s/rad]; default ``2 sqrt(kp)``.
            integral_limit: bound on ``e_I`` [m·s] and [rad·s].
        """
        lim = PANDA_INSERTION_LIMITS
        return cls(
            kp,
            ki,
            kd,
            dim=6,
            integral_limit=integral_limit,
            error_limit=lim.error_limit,
            kp_max=lim.kp_max,
            ki_max=lim.ki_max,
        )

    @property
    def integral(self) -> np.ndarray:
        """The clipped error integral ``e_I`` (dim,) [error unit · s] (a copy)."""
        return self._integral.value

    @property
    def integral_limit(self) -> np.ndarray | None:
        """The per-axis bound on ``e_I`` (dim,), or None."""
        return self._integral.limit

    def reset(self) -> None:
        """Zero the integral (called by tasks on a new target)."""
        self._integral.reset()

    def set_gains(
        self,
        kp: float | np.ndarray | None = None,
        ki: float | np.ndarray | None = None,
        kd: float | np.ndarray | None = None,
    ) -> None:
        """Change gains at run time; a gain left as None keeps its value.

        All given gains are validated first (as in the constructor); on an error nothing
        changes. A new ``ki`` rescales the integral so that ``ki e_I`` is continuous (see the
        class docstring). ``kd`` is not recomputed from a new ``kp``.
        """
        new_kp = self.kp if kp is None else bounded_gain(kp, self.dim, "kp", self.kp_max)
        new_ki = self.ki if ki is None else bounded_gain(ki, self.dim, "ki", self.ki_max)
        new_kd = self.kd if kd is None else bounded_gain(kd, self.dim, "kd", self.kd_max)
        if ki is not None:
            factor = np.divide(self.ki, new_ki, out=np.zeros(self.dim), where=new_ki > 0.0)
            self._integral.rescale(factor)
        self.kp, self.ki, self.kd = new_kp, new_ki, new_kd

    def __call__(
        self,
        t: float,
        error: np.ndarray,
        error_rate: np.ndarray,
        feedforward: np.ndarray | None = None,
    ) -> np.ndarray:
        """The reference (dim,) for error (dim,) and error rate (dim,) at time t [s].

        Raises:
            InvalidShape: an input has the wrong length.
            InvalidInput: an input is not finite, or ``t`` went backwards (nothing changes).
        """
        e = _as_vector(error, self.dim, "error")
        e_rate = _as_vector(error_rate, self.dim, "error_rate")
        ff = None if feedforward is None else _as_vector(feedforward, self.dim, "feedforward")
        if self.error_limit is not None:
            e = np.clip(e, -self.error_limit, self.error_limit)
        e_int = self._integral.update(t, e)
        out = self.kp * e + self.ki * e_int + self.kd * e_rate
        if ff is not None:
            out += ff
        return out

    def __repr__(self) -> str:
        return f"PID(kp={self.kp}, ki={self.ki}, kd={self.kd})"
