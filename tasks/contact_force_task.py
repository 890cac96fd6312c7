"""Contact force tracking: one contact's force variables toward a target."""

from __future__ import annotations

import numpy as np

from wbc.errors import InvalidInput

from .base import ForceTask

__all__ = ["ContactForceTask"]


class ContactForceTask(ForceTask):
    """``λ_c = f*`` for contact ``contact`` (its ``dim`` variables: a 3-D world force for a point
    contact, 12 corner forces or a 6-D wrench for a surface contact) [N, N·m]."""

    def __init__(self, name: str, contact: str, dim: int = 3, *, weight=1.0):
        super().__init__(name, dim, weight=weight)
        self.contact = contact
        self.target = np.zeros(dim)

    def set_target(self, force) -> None:
        f = self._vector(force, self.dim, "force target")
        self.target = f

    def check(self, layout) -> None:
        s = layout.force_slice(self.contact)  # StructureError lists the contacts
        if s.stop - s.start != self.dim:
            raise InvalidInput(
                f"task {self.name!r}: contact {self.contact!r} has {s.stop - s.start} force "
                f"variables, the task {self.dim}"
            )

    def compute_force_rows(self, ctx):
        layout = ctx.layout
        A = np.zeros((self.dim, layout.n_forces))
        s = layout.force_slice_in_lambda(self.contact)
        A[:, s] = np.eye(self.dim)
        return A, self.target
