"""Floating-base dynamics: the unactuated rows of ``M q̈ + h = Sᵀτ + J_cᵀλ``."""

from __future__ import annotations

import numpy as np

from ..formulation import Formulation, Layout
from .base import Constraint

__all__ = ["FloatingBaseDynamics"]


class FloatingBaseDynamics(Constraint):
    """``M_u q̈ − J_cuᵀ λ = −h_u`` for the 6 base rows (inverse dynamics, floating base)."""

    name = "floating_base_dynamics"

    def n_eq(self, layout: Layout) -> int:
        return 6 if layout.formulation is Formulation.INVERSE_DYNAMICS else 0

    def fill(self, ctx, E, e, C, lower, upper):
        if ctx.layout.formulation is not Formulation.INVERSE_DYNAMICS:
            return
        nv = ctx.layout.nv
        E[:, :nv] = ctx.state.M[:6]
        if ctx.layout.n_forces:
            np.negative(ctx.contact_jacobian[:, :6].T, out=E[:, nv:])
        np.negative(ctx.state.h[:6], out=e)
