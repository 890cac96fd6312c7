"""Task base classes: a task fills cost rows ``A x ≈ b`` on the decision vector.

The QP minimises, per priority level, ``Σ_tasks ‖W^{1/2} (A x − b)‖²``.

* :class:`MotionTask`: a subclass fills its Jacobian ``J (k, nv)``, drift ``J̇ v (k,)``, error
  ``e (k,)`` and error rate ``ė (k,)``; the base class asks the task controller for the
  reference acceleration ``a* = ctrl(t, e, ė, a_ff)`` and writes
  ``[J 0] x = a* − J̇ v`` (inverse dynamics) or ``J v = v_ff + K_ik e`` (velocity IK).
* :class:`ForceTask`: a subclass fills ``A_λ (k, n_forces)`` and the force reference; the base
  writes ``[0 A_λ] x = f*``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from wbc.control import PD, TaskController, as_gain
from wbc.errors import InvalidInput, StructureError
from wbc.formulation import Formulation, TickContext

__all__ = ["Task", "MotionTask", "ForceTask"]


class Task(ABC):
    """Common part of every task.

    Args:
        name: unique name in a controller.
        dim: number of cost rows k.
        weight: scalar or per-row weight (k,) (>= 0).
        unit: unit of the error for the status dump (e.g. ``"m"``, ``"rad"``, ``"N"``).
    """

    unit = ""

    def __init__(self, name: str, dim: int, *, weight: float | np.ndarray = 1.0):
        if not isinstance(name, str) or not name:
            raise InvalidInput(f"task name must be a non-empty string, got {name!r}")
        self.name = name
        self.dim = int(dim)
        self.weight = as_gain(weight, self.dim, f"task {name!r} weight")
        #: last computed error (k,), for residuals and the status dump
        self.error = np.zeros(self.dim)

    def set_weight(self, weight: float | np.ndarray) -> None:
        """Change the weight (scalar or (k,)); takes effect at the next tick."""
        self.weight = as_gain(weight, self.dim, f"task {self.name!r} weight")

    @abstractmethod
    def fill(self, ctx: TickContext, A: np.ndarray, b: np.ndarray) -> None:
        """Write the task's rows ``A (k, nx)`` and ``b (k,)`` in place."""

    def _vector(self, value, size: int, what: str) -> np.ndarray:
        """``value`` as a finite float array of shape (size,), or :class:`InvalidInput` naming
        the task, the quantity and the bad value."""
        arr = np.asarray(value, dtype=float)
        if arr.shape != (size,) or not np.all(np.isfinite(arr)):
            raise InvalidInput(
                f"task {self.name!r}: {what} must be {size} finite numbers, got {value!r}"
            )
        return arr

    def frames(self) -> list[str]:
        """Names of the Pinocchio frames the task reads (validated when it is added)."""
        return [getattr(self, a) for a in ("frame", "frame_a", "frame_b") if hasattr(self, a)]

    def supports(self, formulation: Formulation) -> bool:
        return True

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, dim={self.dim})"


class MotionTask(Task):
    """A task on a function of the configuration, ``J q̈ + J̇ v = a*``.

    Args:
        kp: stiffness of the default PD controller [1/s²] (scalar or per row).
        kd: damping of the default PD [1/s]; default ``2 sqrt(kp)``.
        controller: any :class:`~wbc.control.TaskController` instead of the default PD.
        ik_gain: velocity-IK gain [1/s]: ``v* = v_ff + ik_gain · e``.
        weight: see :class:`Task`.

    Subclasses implement :meth:`compute`, which sets ``self.J``, ``self.drift``, ``self.error``,
    ``self.error_rate``; they may set ``self.acceleration_ff`` and ``self.velocity_ff``.
    """

    J: np.ndarray  #: task Jacobian (k, nv), set by compute
    drift: np.ndarray  #: J̇ v (k,), set by compute

    def __init__(
        self,
        name: str,
        dim: int,
        *,
        kp: float | np.ndarray = 100.0,
        kd: float | np.ndarray | None = None,
        controller: TaskController | None = None,
        ik_gain: float | np.ndarray = 10.0,
        weight: float | np.ndarray = 1.0,
    ):
        super().__init__(name, dim, weight=weight)
        self.controller: TaskController = (
            controller if controller is not None else PD(kp, kd, dim=dim)
        )
        self.ik_gain = as_gain(ik_gain, dim, f"task {name!r} ik_gain")
        self.acceleration_ff = np.zeros(dim)
        self.velocity_ff = np.zeros(dim)
        self.error_rate = np.zeros(dim)
        self.reference = np.zeros(dim)

    @abstractmethod
    def compute(self, state) -> None:
        """Set ``J (k, nv)``, ``drift (k,)``, ``error (k,)``, ``error_rate (k,)`` at ``state``."""

    def fill(self, ctx: TickContext, A: np.ndarray, b: np.ndarray) -> None:
        self.compute(ctx.state)
        nv = ctx.layout.nv
        A[:, :nv] = self.J
        if ctx.inverse_dynamics:
            self.reference = self.controller(
                ctx.state.t, self.error, self.error_rate, self.acceleration_ff
            )
            np.subtract(self.reference, self.drift, out=b)
        else:
            self.reference = self.velocity_ff + self.ik_gain * self.error
            b[:] = self.reference

    def _new_target(self) -> None:
        """Subclasses call this when the target changes: the controller forgets its integral."""
        self.controller.reset()


class ForceTask(Task):
    """A task on the contact forces, ``A_λ λ = f*`` (inverse dynamics only).

    Subclasses implement :meth:`compute_force_rows` which returns ``(A_λ (k, n_forces), f* (k,))``
    and sets ``self.error`` from the current solution estimate if they can.
    """

    unit = "N"
    force_task = True

    def supports(self, formulation: Formulation) -> bool:
        return formulation is Formulation.INVERSE_DYNAMICS

    @abstractmethod
    def compute_force_rows(self, ctx: TickContext) -> tuple[np.ndarray, np.ndarray]:
        """``(A_λ (k, n_forces), f* (k,))`` at this tick."""

    def fill(self, ctx: TickContext, A: np.ndarray, b: np.ndarray) -> None:
        if ctx.layout.formulation is not Formulation.INVERSE_DYNAMICS:
            raise StructureError(f"force task {self.name!r} needs the inverse-dynamics formulation")
        A_lambda, target = self.compute_force_rows(ctx)
        A[:, ctx.layout.nv :] = A_lambda  # the q̈ columns stay zero (zeroed at allocation)
        b[:] = target
