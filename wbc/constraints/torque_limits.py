"""Torque limits as linear rows on x: ``τ_min <= M_a q̈ + h_a − J_caᵀ λ <= τ_max``."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..errors import InvalidInput, StructureError
from ..formulation import Formulation, Layout
from ..robot import RobotModel
from .base import Constraint

__all__ = ["TorqueLimits"]


class TorqueLimits(Constraint):
    """Actuator torque bounds (inverse dynamics).

    Args:
        robot: the model; default limits ``±effort_limit`` from the description [N·m or N].
        limits: per-joint override ``{joint: limit}`` (symmetric, > 0) [N·m or N].
    """

    name = "torque_limits"

    def __init__(self, robot: RobotModel, limits: Mapping[str, float] | None = None):
        upper = robot.effort_limit.copy()
        if limits:
            override = robot.joint_vector(limits, default=np.nan)
            given = ~np.isnan(override)
            if np.any(override[given] <= 0):
                bad = {n: v for n, v in limits.items() if not v > 0}
                raise InvalidInput(f"torque limits must be > 0, got {bad}")
            upper[given] = override[given]
        upper[~(upper > 0)] = np.inf  # 0 in a URDF means "not given"
        self.upper = upper
        self.lower = -upper
        self._act = robot.v_joints
        self._na = robot.na

    def n_in(self, layout: Layout) -> int:
        if layout.formulation is not Formulation.INVERSE_DYNAMICS:
            raise StructureError("torque limits need the inverse-dynamics formulation")
        return self._na

    def fill(self, ctx, E, e, C, lower, upper):
        state, nv = ctx.state, ctx.layout.nv
        a = self._act
        C[:, :nv] = state.M[a]
        if ctx.layout.n_forces:
            np.negative(ctx.contact_jacobian[:, a].T, out=C[:, nv:])
        h = state.h[a]
        np.subtract(self.lower, h, out=lower)
        np.subtract(self.upper, h, out=upper)
