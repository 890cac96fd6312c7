"""Cartesian impedance task: a frame behaves like a spring-damper toward its target.

The impedance law gives a wrench ``F = K e + D ė (+ K_I e_I)`` [N; N·m]. The same end-effector
behaviour as the torque law ``τ = Jᵀ F + h`` is obtained in the inverse-dynamics QP by the task

.. math:: J q̈ = Λ^{-1} F, \\qquad Λ^{-1} = J M^{-1} Jᵀ

(``τ = Jᵀ F + h`` gives ``q̈ = M^{-1} Jᵀ F``), so lower-priority tasks act in its null space
and the constraints (torque limits) still hold. The damping is critical by default,
``D = Λ^{1/2} K^{1/2} + K^{1/2} Λ^{1/2}`` (``2 sqrt(Λ K)`` per axis), recomputed every tick
from the current ``Λ``, and the stiffness can change every tick.
"""

from __future__ import annotations

import numpy as np

from wbc.errors import InvalidInput
from wbc.formulation import Formulation
from wbc.impedance import CartesianImpedance

from .frame_task import FrameTask

__all__ = ["CartesianImpedanceTask"]


class CartesianImpedanceTask(FrameTask):
    """Impedance of frame ``frame`` about its target pose (world-aligned axes).

    Args:
        frame: Pinocchio frame name.
        stiffness: (6,) or scalar [N/m for x, y, z; N·m/rad for rx, ry, rz].
        damping: None for critical damping, else diagonal (6,) [N·s/m; N·m·s/rad].
        impedance: a ready :class:`~wbc.impedance.CartesianImpedance` (overrides the gains,
            e.g. ``CartesianImpedance.panda_insertion(...)`` with the integral and clipping).
        singular_damping: Tikhonov term added to ``J M⁻¹ Jᵀ`` before inverting it for Λ.
        (others): see :class:`FrameTask` (mask selects axes; the law is 6-D before masking).
    """

    unit = "m|rad"

    def __init__(
        self,
        name: str,
        frame: str,
        *,
        stiffness=(500.0, 500.0, 500.0, 30.0, 30.0, 30.0),
        damping=None,
        impedance: CartesianImpedance | None = None,
        singular_damping: float = 1e-6,
        **kwargs,
    ):
        super().__init__(name, frame, **kwargs)
        if impedance is None:
            impedance = CartesianImpedance(stiffness, damping, dim=self.dim)
        if impedance.dim != self.dim:
            raise InvalidInput(
                f"task {name!r}: impedance law has dim {impedance.dim}, the task {self.dim} rows"
            )
        self.impedance = impedance
        self.controller = impedance
        self.singular_damping = float(singular_damping)
        self.wrench = np.zeros(self.dim)  #: last commanded wrench [N; N·m]
        self._eye = np.eye(self.dim)

    def supports(self, formulation: Formulation) -> bool:
        return formulation is Formulation.INVERSE_DYNAMICS

    def set_stiffness(self, stiffness) -> None:
        """New stiffness (k,) [N/m; N·m/rad], effective this tick (validated, no jump)."""
        self.impedance.set_stiffness(stiffness)

    def task_inertia_inverse(self, state) -> np.ndarray:
        """``Λ⁻¹ = J M⁻¹ Jᵀ (k, k)`` for the current rows."""
        J = self.J
        return J @ state.M_inv @ J.T

    def fill(self, ctx, A, b) -> None:
        self.compute(ctx.state)
        nv = ctx.layout.nv
        A[:, :nv] = self.J
        Linv = self.task_inertia_inverse(ctx.state)
        # one symmetric factorization gives Λ = (Λ⁻¹ + εI)⁻¹ and Λ½ for the damping
        eigval, eigvec = np.linalg.eigh(Linv + self.singular_damping * self._eye)
        self._set_law_inertia(1.0 / eigval, eigvec)
        self.wrench = self.wrench_command(ctx.state.t)
        np.matmul(Linv, self.wrench, out=b)
        self.reference = b + self.drift

    def _set_law_inertia(self, eigenvalues: np.ndarray, eigenvectors: np.ndarray) -> None:
        """Give the law ``Λ = V diag(λ) Vᵀ`` (world-aligned axes)."""
        self.impedance.set_inertia_eig(eigenvalues, eigenvectors)

    def wrench_command(self, t: float) -> np.ndarray:
        """The impedance wrench for this tick's error (subclasses add force control)."""
        return self.impedance(t, self.error, self.error_rate)
