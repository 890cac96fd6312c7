"""CoP / ZMP tracking: the zero-moment point of the contact forces at a target point."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .base import ForceTask

__all__ = ["ZmpTask"]


def _skew(r):
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


class ZmpTask(ForceTask):
    """The horizontal moment of the contact forces about the target ZMP ``z* = (x, y, h)`` is
    zero: ``[(Φ_τ − [z*]_× Φ_f) λ]_{x,y} = 0`` [N·m], i.e. the ZMP (the CoP of all listed
    contacts) is at ``z*``. With one surface contact this is that contact's CoP.

    Args:
        contacts: names of the contacts (default: all active contacts).
        ground_height: height of the ground plane [m].
    """

    unit = "N·m"

    def __init__(
        self,
        name: str = "zmp",
        contacts: Sequence[str] | None = None,
        *,
        ground_height=0.0,
        weight=1.0,
    ):
        super().__init__(name, 2, weight=weight)
        self.contact_names = None if contacts is None else list(contacts)
        self.ground_height = float(ground_height)
        self.target = np.zeros(2)

    def set_target(self, zmp_xy) -> None:
        z = self._vector(zmp_xy, 2, "ZMP target [m]")
        self.target = z

    def check(self, layout) -> None:
        for n in self.contact_names or []:
            layout.force_slice(n)

    def compute_force_rows(self, ctx):
        layout, state = ctx.layout, ctx.state
        names = self.contact_names or [c.name for c in layout.contacts]
        by_name = {c.name: c for c in layout.contacts}
        z = np.array([self.target[0], self.target[1], self.ground_height])
        A = np.zeros((2, layout.n_forces))
        Sz = _skew(z)
        for n in names:
            Phi_f, Phi_t = by_name[n].world_force_map(state)
            A[:, layout.force_slice_in_lambda(n)] = (Phi_t - Sz @ Phi_f)[:2]
        return A, np.zeros(2)
