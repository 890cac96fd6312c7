"""The decision vector of the QP and the per-tick context handed to tasks and constraints.

Inverse dynamics (``Formulation.INVERSE_DYNAMICS``): ``x = [q̈ (nv); λ (n_forces)]`` where λ
stacks the active contacts' force variables in the order they were added. Torques are not
decision variables; they are recovered from

.. math:: τ = S (M q̈ + h − J_cᵀ λ)

which is affine in x, so torque limits and torque costs are linear rows on x.

Velocity IK (``Formulation.VELOCITY_IK``): ``x = v (nv)``, the velocity command of one
control period ``dt``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from .contacts import Contact
from .errors import StructureError
from .state import RobotState

__all__ = ["Formulation", "Layout", "TickContext"]


class Formulation(Enum):
    """What the QP decides."""

    INVERSE_DYNAMICS = "inverse_dynamics"  #: x = [q̈; λ]
    VELOCITY_IK = "velocity_ik"  #: x = v


class Layout:
    """Where each block of variables sits in x.

    Args:
        nv: number of generalized velocities.
        contacts: the active contacts, in order (ignored for velocity IK: no force variables).
        formulation: the formulation.
    """

    def __init__(self, nv: int, contacts: list[Contact], formulation: Formulation):
        self.nv = nv
        self.formulation = formulation
        self.contacts = list(contacts)
        self.force_slices: dict[str, slice] = {}
        offset = nv
        if formulation is Formulation.INVERSE_DYNAMICS:
            for c in contacts:
                self.force_slices[c.name] = slice(offset, offset + c.dim)
                offset += c.dim
        self.nx = offset
        self.n_forces = offset - nv
        self.qdd = slice(0, nv)
        self.forces = slice(nv, offset)

    def force_slice(self, contact: str) -> slice:
        """Slice of contact ``contact``'s forces in x; raises :class:`StructureError` if absent."""
        try:
            return self.force_slices[contact]
        except KeyError:
            raise StructureError(
                f"no active contact {contact!r} in this problem; active contacts: "
                f"{list(self.force_slices)}"
            ) from None

    def force_slice_in_lambda(self, contact: str) -> slice:
        """Slice of contact ``contact``'s forces within λ (not x)."""
        s = self.force_slice(contact)
        return slice(s.start - self.nv, s.stop - self.nv)


@dataclass
class TickContext:
    """What tasks and constraints see during one tick (filled by the controller).

    Attributes:
        state: the robot state, already updated.
        layout: the variable layout.
        dt: the control period [s].
        contact_jacobian: stacked contact Jacobians ``J_c (n_forces, nv)``.
        contact_drift: stacked ``J̇_c v (n_forces,)``.
    """

    state: RobotState
    layout: Layout
    dt: float
    contact_jacobian: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    contact_drift: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __post_init__(self) -> None:
        #: the formulation is inverse dynamics (a plain bool: cheap to test per task per tick)
        self.inverse_dynamics = self.layout.formulation is Formulation.INVERSE_DYNAMICS

    @property
    def formulation(self) -> Formulation:
        return self.layout.formulation
