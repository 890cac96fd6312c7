"""Centre-of-mass task."""

from __future__ import annotations

import numpy as np

from wbc.errors import InvalidInput, InvalidShape

from .base import MotionTask

__all__ = ["ComTask"]


class ComTask(MotionTask):
    """``J_com q̈ + J̇_com v = a*`` on the CoM (3 rows, or the axes in ``mask``) [m].

    Until :meth:`set_target` is called, the target is the CoM seen at the first tick.

    Args:
        mask: 3 booleans choosing x, y, z (e.g. ``(1, 1, 0)`` for the horizontal CoM).
    """

    unit = "m"

    def __init__(self, name: str = "com", *, mask=(1, 1, 1), **kwargs):
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (3,) or not mask.any():
            raise InvalidShape(f"task {name!r} mask", mask.shape, "(3,) with at least one axis")
        self.rows = np.flatnonzero(mask)
        super().__init__(name, len(self.rows), **kwargs)
        self.target = np.zeros(3)
        self.target_velocity = np.zeros(3)
        self.target_acceleration = np.zeros(3)
        self._hold_first = True  # without a target, hold the CoM of the first tick

    def set_target(self, position, velocity=None, acceleration=None) -> None:
        """Target CoM position (3,) [m], velocity [m/s], acceleration [m/s²] (world)."""
        vals = []
        for what, val in (
            ("position", position),
            ("velocity", velocity),
            ("acceleration", acceleration),
        ):
            arr = np.zeros(3) if val is None else np.asarray(val, dtype=float)
            if arr.shape != (3,) or not np.all(np.isfinite(arr)):
                raise InvalidInput(
                    f"task {self.name!r}: CoM {what} must be 3 finite numbers, got {arr}"
                )
            vals.append(arr)
        self.target, self.target_velocity, self.target_acceleration = vals
        self._hold_first = False
        self._new_target()

    def compute(self, state) -> None:
        if self._hold_first:
            self.set_target(state.com.copy())
        r = self.rows
        self.J = state.com_jacobian[r]
        self.drift = state.com_drift[r]
        self.error = (self.target - state.com)[r]
        self.error_rate = (self.target_velocity - state.com_velocity)[r]
        self.acceleration_ff = self.target_acceleration[r]
        self.velocity_ff = self.target_velocity[r]
