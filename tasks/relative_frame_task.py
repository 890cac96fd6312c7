"""Relative frame task: the pose of frame A in frame B (e.g. one hand relative to the other)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbc.errors import InvalidInput
from wbc.state import Reference

from .base import MotionTask

__all__ = ["RelativeFrameTask"]


def _skew(r):
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


class RelativeFrameTask(MotionTask):
    """Drive ``transform_a_to_b`` to a target.

    Rows are [linear; angular] in frame B's axes: ``p_rel = R_bᵀ (p_a − p_b)``,
    ``ω_rel = R_bᵀ (ω_a − ω_b)``. With world-aligned Jacobians ``J_a, J_b``:

    .. math::
        \\dot p_{rel} = R_bᵀ (v_a − v_b + [p_a − p_b]_× ω_b), \\qquad
        ω_{rel} = R_bᵀ (ω_a − ω_b)

    The drift adds the derivative of the rotation ``R_bᵀ`` (``−[ω_b]×`` terms) at ``q̈ = 0``.

    Args:
        frame_a: the moving frame.
        frame_b: the reference frame.
        mask: 6 booleans [x, y, z, rx, ry, rz] in frame B's axes.
    """

    unit = "m|rad"

    def __init__(self, name: str, frame_a: str, frame_b: str, *, mask=(1, 1, 1, 1, 1, 1), **kwargs):
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (6,) or not mask.any():
            raise InvalidInput(f"task {name!r}: mask must be 6 booleans with at least one set")
        self.rows = np.flatnonzero(mask)
        super().__init__(name, len(self.rows), **kwargs)
        self.frame_a, self.frame_b = frame_a, frame_b
        self.target = pin.SE3.Identity()

    def set_target(self, transform_a_to_b: pin.SE3) -> None:
        if not isinstance(transform_a_to_b, pin.SE3):
            raise InvalidInput(f"task {self.name!r}: target must be a pinocchio.SE3")
        self.target = transform_a_to_b.copy()
        self._new_target()

    def compute(self, state) -> None:
        Ja = state.jacobian(self.frame_a, Reference.LOCAL_WORLD_ALIGNED)
        Jb = state.jacobian(self.frame_b, Reference.LOCAL_WORLD_ALIGNED)
        aa = state.drift(self.frame_a, Reference.LOCAL_WORLD_ALIGNED)
        ab = state.drift(self.frame_b, Reference.LOCAL_WORLD_ALIGNED)
        Pa, Pb = state.placement(self.frame_a), state.placement(self.frame_b)
        Rb = Pb.rotation
        d = Pa.translation - Pb.translation
        v = state.v
        va, vb = Ja @ v, Jb @ v
        wb = vb[3:]
        ddot = va[:3] - vb[:3]  # world rate of d
        J6 = np.empty((6, Ja.shape[1]))
        J6[:3] = Rb.T @ (Ja[:3] - Jb[:3] + _skew(d) @ Jb[3:])
        J6[3:] = Rb.T @ (Ja[3:] - Jb[3:])
        # rates in B's axes: ṗ_rel = Rbᵀ(ḋ − ω_b × d); its derivative at q̈ = 0:
        # Rbᵀ(d̈ − α_b × d − ω_b × ḋ) − ω_b_B × ṗ_rel, with d̈ = a_a − a_b (classical)
        wb_B = Rb.T @ wb
        prel_dot = Rb.T @ (ddot - np.cross(wb, d))
        drift = np.empty(6)
        drift[:3] = Rb.T @ (aa[:3] - ab[:3] - np.cross(ab[3:], d) - np.cross(wb, ddot)) - np.cross(
            wb_B, prel_dot
        )
        wrel_B = Rb.T @ (va[3:] - wb)
        drift[3:] = Rb.T @ (aa[3:] - ab[3:]) - np.cross(wb_B, wrel_B)
        rel = Pb.actInv(Pa)
        e = np.empty(6)
        e[:3] = self.target.translation - rel.translation
        e[3:] = pin.log3(self.target.rotation @ rel.rotation.T)
        r = self.rows
        self.J = J6[r]
        self.drift = drift[r]
        self.error = e[r]
        self.error_rate = -(J6 @ v)[r]
        self.velocity_ff = np.zeros(self.dim)
