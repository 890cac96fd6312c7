"""Internal (squeeze) force: force closure without changing the object wrench."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wbc.errors import InvalidInput
from wbc.grasp import grasp_matrix, internal_force_projector

from .base import ForceTask

__all__ = ["SqueezeForceTask"]


class SqueezeForceTask(ForceTask):
    """``P λ = P λ_sq``: the internal part (null space of the grasp matrix) of the contact forces
    tracks a squeeze pattern in which each contact presses with ``normal_force`` along its
    normal. Because ``P`` removes every component that changes the object wrench, this task
    never fights an :class:`ObjectWrenchTask`.

    Args:
        contacts: names of the point contacts on the object (>= 2).
        normal_force: squeeze per contact [N] (> 0).
    """

    def __init__(
        self, name: str, contacts: Sequence[str], *, normal_force: float = 1.0, weight=1.0
    ):
        if len(contacts) < 2:
            raise InvalidInput(
                f"task {name!r}: a squeeze needs >= 2 contacts, got {list(contacts)}"
            )
        super().__init__(name, 3 * len(contacts), weight=weight)
        self.contact_names = list(contacts)
        self.set_normal_force(normal_force)
        self.center = np.zeros(3)

    def set_normal_force(self, normal_force: float) -> None:
        if not (np.isfinite(normal_force) and normal_force > 0):
            raise InvalidInput(
                f"task {self.name!r}: normal_force must be > 0 [N], got {normal_force}"
            )
        self.normal_force = float(normal_force)

    def set_object_center(self, center) -> None:
        c = self._vector(center, 3, "object centre")
        self.center = c

    def check(self, layout) -> None:
        for n in self.contact_names:
            layout.force_slice(n)

    def compute_force_rows(self, ctx):
        layout, state = ctx.layout, ctx.state
        by_name = {c.name: c for c in layout.contacts}
        contacts = [by_name[n] for n in self.contact_names]
        points = np.array([c.position(state) for c in contacts])
        P = internal_force_projector(grasp_matrix(points, self.center))
        pattern = self.normal_force * np.concatenate([c.normal for c in contacts])
        A = np.zeros((self.dim, layout.n_forces))
        for i, n in enumerate(self.contact_names):
            A[:, layout.force_slice_in_lambda(n)] = P[:, 3 * i : 3 * i + 3]
        return A, P @ pattern
