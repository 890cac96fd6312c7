"""Cartesian impedance task: a frame behaves like a spring-damper toward its target.

The impedance law gives a wrench ``F = K e + D ė (+ K_I e_I)`` [N; N·m]. The same end-effector
behaviour as the torque law ``τ = Jᵀ F + h`` is obtained in the inverse-dynamics QP by the task

.. math:: J q̈ = Λ^{-1} F, \\qquad Λ^{-1} = J M^{-1} Jᵀ

(``τ = Jᵀ F + h`` gives ``q̈ = M^{-1} Jᵀ F``), so lower-priority tasks act in its null space
and the constraints (torque limits) still hold. The damping is critical by default,
``D = Λ^{1/2} K^{1/2} + K^{1/2} Λ^{1/2}`` (``2 sqrt(Λ K)`` per axis), recomputed every tick
from the current ``Λ``, and the stiffness can change every tick.

**Inertia shaping** (``decoupled_axes``, none by default): the task is instead

.. math:: J q̈ = Λ_d^{-1} F

with ``Λ_d`` the task-space inertia ``Λ`` in the law's axes (world-aligned; the task frame of
a hybrid task) whose off-diagonal terms in the rows and columns of the decoupled axes are
zeroed, and the critical damping uses ``Λ_d``. A decoupled axis is its own mass-spring-damper
of mass ``Λ_ii``: a wrench on it accelerates it only, and a wrench on the other axes does not
accelerate it (the other axes keep their coupled block of ``Λ``). All axes decoupled:
``Λ_d = diag(Λ)``. The torque realising it is ``Jᵀ Λ Λ_d⁻¹ F + h`` (the commanded part;
an external force still meets the arm's ``Λ``). Why: at the Panda's insertion pose ``Λ`` has
an x-z term of -3.3 kg (``Λ_zz`` 8.2 kg), so under ``Λ⁻¹ F`` a pure z command also moves the
tip sideways (0.2-0.5 mm per mm of descent); decoupling z removes that. ``Λ_d`` is positive
definite whenever ``Λ`` is (a principal block and positive diagonal entries).
"""

from __future__ import annotations

import numpy as np

from wbc.errors import InvalidInput, InvalidShape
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
        decoupled_axes: (k,) booleans in the law's axes, True = decoupled by inertia shaping
            (module docstring); None / all False: the plain ``J q̈ = Λ⁻¹ F``. Settable any
            tick with :meth:`set_decoupled_axes`.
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
        decoupled_axes=None,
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
        self.set_decoupled_axes(
            np.zeros(self.dim, dtype=bool) if decoupled_axes is None else decoupled_axes
        )

    def supports(self, formulation: Formulation) -> bool:
        return formulation is Formulation.INVERSE_DYNAMICS

    def set_stiffness(self, stiffness) -> None:
        """New stiffness (k,) [N/m; N·m/rad], effective this tick (validated, no jump)."""
        self.impedance.set_stiffness(stiffness)

    def set_decoupled_axes(self, axes) -> None:
        """Axes (k,) booleans of the law decoupled by inertia shaping (module docstring),
        effective this tick; all False: the plain ``J q̈ = Λ⁻¹ F``.

        Raises:
            InvalidShape: not (k,). InvalidInput: not booleans (nothing changes).
        """
        arr = np.asarray(axes)
        if arr.shape != (self.dim,):
            raise InvalidShape(f"task {self.name!r} decoupled_axes", arr.shape, (self.dim,))
        if arr.dtype != bool and not np.all((arr == 0) | (arr == 1)):
            raise InvalidInput(
                f"task {self.name!r}: decoupled_axes must be booleans (or 0 / 1), got {arr}"
            )
        decoupled = arr.astype(bool)
        self.decoupled_axes = decoupled
        # entries of Λ kept in Λ_d: the diagonal and the block of the coupled axes
        self._kept_inertia = (
            np.outer(~decoupled, ~decoupled) | np.eye(self.dim, dtype=bool)
        ).astype(float)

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
        if self.decoupled_axes.any():
            Linv = self._shape_inertia(eigval, eigvec)
        else:
            self._set_law_inertia(1.0 / eigval, eigvec)
        self.wrench = self.wrench_command(ctx.state.t)
        np.matmul(Linv, self.wrench, out=b)
        self.reference = b + self.drift

    def law_axes(self) -> np.ndarray:
        """``R (k×k)``: world from the law's axes (here the identity: world-aligned rows)."""
        return self._eye

    def _shape_inertia(self, eigval: np.ndarray, eigvec: np.ndarray) -> np.ndarray:
        """Inertia shaping: give the law ``Λ_d`` and return ``Λ_d⁻¹`` (world-aligned axes),
        from the factorization ``Λ⁻¹ + εI = V diag(eigval) Vᵀ``."""
        R = self.law_axes()
        RV = R.T @ eigvec
        shaped = ((RV / eigval) @ RV.T) * self._kept_inertia  # Λ_d in the law's axes
        eig_d, vec_d = np.linalg.eigh(shaped)
        vec_world = R @ vec_d
        self._set_law_inertia(eig_d, vec_world)
        return (vec_world / eig_d) @ vec_world.T

    def _set_law_inertia(self, eigenvalues: np.ndarray, eigenvectors: np.ndarray) -> None:
        """Give the law ``Λ = V diag(λ) Vᵀ`` (world-aligned axes)."""
        self.impedance.set_inertia_eig(eigenvalues, eigenvectors)

    def wrench_command(self, t: float) -> np.ndarray:
        """The impedance wrench for this tick's error (subclasses add force control)."""
        return self.impedance(t, self.error, self.error_rate)
