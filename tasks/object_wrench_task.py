"""Object wrench through the grasp matrix: point contacts together produce a desired wrench."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wbc.contacts import PointContact
from wbc.errors import InvalidInput, StructureError
from wbc.grasp import grasp_matrix

from .base import ForceTask

__all__ = ["ObjectWrenchTask"]


class ObjectWrenchTask(ForceTask):
    """``−G λ_contacts = w*``: the wrench on the object [N; N·m] about its centre, world axes.

    The contact points are the contacts' points this tick (``PointContact.position``: the frame
    origin moved by ``surface_offset`` onto the object surface); the object centre is set by
    :meth:`set_object_center` (from the object-pose estimate). The target wrench usually comes
    from an object-level controller plus gravity compensation, e.g.
    ``w* = [m (a* − g); I α*]``.

    :meth:`set_moment_axes` expresses the moment rows (and their target) in other axes, e.g.
    the object's body axes, so that a per-row weight can weigh the moment about each body axis
    (by the object's inertia about it, say).

    Args:
        contacts: names of the point contacts on the object.
        mask: 6 booleans choosing the wrench rows [fx, fy, fz, τx, τy, τz] (τ in the moment
            axes).
    """

    unit = "N|N·m"

    def __init__(self, name: str, contacts: Sequence[str], *, mask=(1, 1, 1, 1, 1, 1), weight=1.0):
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (6,) or not mask.any():
            raise InvalidInput(f"task {name!r}: mask must be 6 booleans with at least one set")
        if len(contacts) < 1:
            raise InvalidInput(f"task {name!r}: needs at least one contact")
        self.rows = np.flatnonzero(mask)
        super().__init__(name, len(self.rows), weight=weight)
        self.contact_names = list(contacts)
        self.center = np.zeros(3)
        self.target = np.zeros(6)
        self.moment_axes: np.ndarray | None = None  # None: world axes

    def set_object_center(self, center) -> None:
        c = self._vector(center, 3, "object centre")
        self.center = c

    def set_moment_axes(self, rotation) -> None:
        """The moment rows along the columns of ``rotation`` (3, 3) (world from those axes,
        e.g. the object's orientation), or None for the world axes. The target stays given
        in world axes (:meth:`set_target`)."""
        if rotation is None:
            self.moment_axes = None
            return
        R = np.asarray(rotation, dtype=float)
        if R.shape != (3, 3) or not np.all(np.isfinite(R)):
            raise InvalidInput(f"task {self.name!r}: moment axes must be a finite (3, 3) matrix")
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6):
            raise InvalidInput(f"task {self.name!r}: moment axes must be a rotation matrix")
        self.moment_axes = R.copy()

    def set_target(self, wrench) -> None:
        """Desired wrench on the object (6,) [N; N·m] about its centre, world axes."""
        w = self._vector(wrench, 6, "wrench")
        self.target = w

    def check(self, layout) -> None:
        names = {c.name: c for c in layout.contacts}
        for n in self.contact_names:
            layout.force_slice(n)
            if not isinstance(names[n], PointContact):
                raise StructureError(f"task {self.name!r}: contact {n!r} is not a PointContact")
        # cached for the ticks of this structure: frames and force columns of the contacts
        self._contacts = [names[n] for n in self.contact_names]
        self._columns = np.concatenate(
            [
                np.arange(
                    layout.force_slice_in_lambda(n).start, layout.force_slice_in_lambda(n).stop
                )
                for n in self.contact_names
            ]
        )
        self._A = np.zeros((6, layout.n_forces))

    def grasp_matrix(self, state) -> np.ndarray:
        """``G (6, 3n)`` of the listed contacts at this tick."""
        points = np.array([c.position(state) for c in self._contacts])
        return grasp_matrix(points, self.center)

    def compute_force_rows(self, ctx):
        A = self._A
        A[:, self._columns] = self.grasp_matrix(ctx.state)
        np.negative(A, out=A)
        target = self.target
        if self.moment_axes is not None:
            A[3:] = self.moment_axes.T @ A[3:]
            target = np.r_[target[:3], self.moment_axes.T @ target[3:]]
        if self.rows.size == 6:
            return A, target
        return A[self.rows], target[self.rows]
