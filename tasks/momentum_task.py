"""Centroidal momentum task: linear and / or angular momentum about the CoM."""

from __future__ import annotations

import numpy as np

from wbc.control import PD
from wbc.errors import InvalidInput
from wbc.formulation import Formulation

from .base import MotionTask

__all__ = ["MomentumTask"]


class MomentumTask(MotionTask):
    """``A_g q̈ + Ȧ_g v = ḣ*`` with ``ḣ* = ḣ_ff + kp (h* − A_g v)``.

    The error is a momentum error ``h* − h`` [kg·m/s, kg·m²/s], so the default controller is
    proportional only (``kd = 0``).

    Args:
        mask: 6 booleans [linear x, y, z, angular x, y, z]. ``MomentumTask.angular(...)`` and
            ``MomentumTask.linear(...)`` are shortcuts.
        kp: gain [1/s].
    """

    unit = "kg·m(²)/s"

    def __init__(self, name: str = "momentum", *, mask=(1, 1, 1, 1, 1, 1), kp=10.0, **kwargs):
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (6,) or not mask.any():
            raise InvalidInput(f"task {name!r}: mask must be 6 booleans with at least one set")
        self.rows = np.flatnonzero(mask)
        dim = len(self.rows)
        kwargs.setdefault("controller", PD(kp, 0.0, dim=dim))
        super().__init__(name, dim, **kwargs)
        self.target = np.zeros(6)
        self.target_rate = np.zeros(6)

    def supports(self, formulation: Formulation) -> bool:
        return formulation is Formulation.INVERSE_DYNAMICS

    @classmethod
    def angular(cls, name: str = "angular_momentum", **kwargs) -> MomentumTask:
        return cls(name, mask=(0, 0, 0, 1, 1, 1), **kwargs)

    @classmethod
    def linear(cls, name: str = "linear_momentum", **kwargs) -> MomentumTask:
        return cls(name, mask=(1, 1, 1, 0, 0, 0), **kwargs)

    def set_target(self, momentum, rate=None) -> None:
        """Target momentum (6,) and its rate (6,), [linear; angular]."""
        h = np.asarray(momentum, dtype=float)
        hd = np.zeros(6) if rate is None else np.asarray(rate, dtype=float)
        if (
            h.shape != (6,)
            or hd.shape != (6,)
            or not (np.isfinite(h).all() and np.isfinite(hd).all())
        ):
            raise InvalidInput(f"task {self.name!r}: momentum and rate must be 6 finite numbers")
        self.target, self.target_rate = h, hd
        self._new_target()

    def compute(self, state) -> None:
        r = self.rows
        Ag = state.centroidal_matrix
        self.J = Ag[r]
        self.drift = state.centroidal_drift[r]
        self.error = (self.target - Ag @ state.v)[r]
        self.error_rate = np.zeros(self.dim)
        self.acceleration_ff = self.target_rate[r]
