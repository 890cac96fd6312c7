"""Contact constraints: rigid-contact acceleration, friction pyramid, force and CoP bounds."""

from __future__ import annotations

import numpy as np

from ..formulation import Formulation, Layout
from .base import Constraint

__all__ = ["ContactConstraints"]


class ContactConstraints(Constraint):
    """All rows that the active contacts bring.

    * rigid contacts: ``J_c q̈ = −J̇_c v`` (inverse dynamics) or ``J_c v = 0`` (velocity IK);
    * every contact (inverse dynamics): its friction pyramid, normal-force bounds and, for a
      surface wrench, centre-of-pressure bounds, on its own force variables.
    """

    name = "contacts"

    def n_eq(self, layout: Layout) -> int:
        return sum(c.n_motion for c in layout.contacts if c.rigid)

    def n_in(self, layout: Layout) -> int:
        if layout.formulation is not Formulation.INVERSE_DYNAMICS:
            return 0
        return sum(c.n_inequalities for c in layout.contacts)

    def fill(self, ctx, E, e, C, lower, upper):
        layout, state = ctx.layout, ctx.state
        nv = layout.nv
        ID = layout.formulation is Formulation.INVERSE_DYNAMICS
        row_eq = 0
        row_in = 0
        offset = 0  # row of the contact in the stacked contact Jacobian
        for contact in layout.contacts:
            k = contact.dim
            if contact.rigid:
                km = contact.n_motion
                if ID and km == k:  # same rows as the force Jacobian: reuse them
                    E[row_eq : row_eq + k, :nv] = ctx.contact_jacobian[offset : offset + k]
                    np.negative(ctx.contact_drift[offset : offset + k], out=e[row_eq : row_eq + k])
                else:
                    Jm, dm = contact.motion_rows(state)
                    E[row_eq : row_eq + km, :nv] = Jm
                    if ID:
                        np.negative(dm, out=e[row_eq : row_eq + km])
                    else:
                        e[row_eq : row_eq + km] = 0.0
                row_eq += km
            if ID:
                m = contact.n_inequalities
                s = layout.force_slices[contact.name]
                contact.inequality_rows(
                    state,
                    C[row_in : row_in + m, s],
                    lower[row_in : row_in + m],
                    upper[row_in : row_in + m],
                )
                row_in += m
            offset += k
