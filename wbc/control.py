"""The controller protocol: (time, measured task state, reference) -> task reference.

A task measures its error ``e = x_des ⊖ x`` (k,) and error rate ``ė = ẋ_des − ẋ`` (k,); a
controller turns them, with an optional feedforward term (k,), into the task's reference:
an acceleration [m/s², rad/s²] for inverse-dynamics motion tasks, a velocity for velocity IK,
or a wrench [N, N·m] for force tasks. PD, PID, impedance, LQR and MPC controllers all have this
shape, so a task switches controller by assignment.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from .errors import InvalidInput, InvalidShape

__all__ = ["TaskController", "PD", "as_gain"]


@runtime_checkable
class TaskController(Protocol):
    """What a task needs from a controller."""

    def reset(self) -> None:
        """Forget internal state (integrals, filters). Called when the task target changes."""

    def __call__(
        self,
        t: float,
        error: np.ndarray,
        error_rate: np.ndarray,
        feedforward: np.ndarray | None = None,
    ) -> np.ndarray:
        """Return the task reference (k,) for error (k,) and error rate (k,) at time t [s]."""
        ...


def as_gain(value: float | np.ndarray, dim: int, name: str, *, maximum: float | None = None):
    """A non-negative per-axis gain vector (dim,) from a scalar or an array.

    Raises :class:`InvalidInput` for negative, non-finite or (with ``maximum``) too large
    values, and :class:`InvalidShape` for a wrong length. Nothing is clipped silently.
    """
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(dim, float(arr))
    if arr.shape != (dim,):
        raise InvalidShape(name, arr.shape, (dim,))
    if not np.all(np.isfinite(arr)) or np.any(arr < 0.0):
        raise InvalidInput(f"{name} must be finite and >= 0, got {arr}")
    if maximum is not None and np.any(arr > maximum):
        raise InvalidInput(f"{name} must be <= {maximum}, got {arr}")
    return arr


class PD:
    """The default task controller: ``r = ff + kp e + kd ė``.

    Args:
        kp: proportional gain(s) [1/s²] (scalar or per axis).
        kd: derivative gain(s) [1/s]; default ``2 sqrt(kp)`` (critical damping for a unit mass).
        dim: task dimension.
    """

    def __init__(self, kp: float | np.ndarray, kd: float | np.ndarray | None = None, *, dim: int):
        self.dim = dim
        self.kp = as_gain(kp, dim, "kp")
        self.kd = 2.0 * np.sqrt(self.kp) if kd is None else as_gain(kd, dim, "kd")

    def reset(self) -> None:
        return None

    def __call__(self, t, error, error_rate, feedforward=None):
        out = self.kp * error + self.kd * error_rate
        if feedforward is not None:
            out += feedforward
        return out

    def __repr__(self) -> str:
        return f"PD(kp={self.kp}, kd={self.kd})"


def _check_finite(name: str, value: np.ndarray) -> None:
    if not np.all(np.isfinite(value)):
        raise InvalidInput(f"{name} has non-finite entries: {value}")
