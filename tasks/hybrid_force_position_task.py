"""Hybrid force-position task: position-controlled and force-controlled axes in a task frame."""

from __future__ import annotations

import numpy as np

from wbc.control import as_gain
from wbc.errors import InvalidInput, InvalidShape
from wbc.pid import ClippedIntegral

from .cartesian_impedance_task import CartesianImpedanceTask

__all__ = ["HybridForcePositionTask"]


class HybridForcePositionTask(CartesianImpedanceTask):
    """Per-axis selection in a task frame ``R_task`` (world from task axes).

    With the selection ``S = diag(position_axes)`` in task axes, the commanded wrench is

    .. math::
        F_{task} = S\\,F_{imp}(e_{task}, ė_{task})
                 + (I − S)\\,\\big(f^* + k_f (f^* − f_{meas}) + k_{fi} ∫(f^* − f_{meas}) − d_f ẋ_{task}\\big)

    where ``f_meas`` is the measured wrench **the robot applies on the environment** (from a
    wrist force-torque sensor) in task axes. The world wrench ``F = blkdiag(R, R) F_task`` is
    realised as in :class:`CartesianImpedanceTask`: ``J q̈ = Λ⁻¹ F``, or with
    ``decoupled_axes`` (task axes) the inertia-shaped ``J q̈ = Λ_d⁻¹ F`` (e.g. a decoupled
    force axis and the position axes do not accelerate each other).

    **Approach field** (:meth:`set_approach`, off by default): on a force-controlled task z
    axis the damping acts on the velocity relative to ``v_ref = −min(h / τ, v_max)``, with
    ``h ≥ 0`` the frame's height above the plane ``z_task = plane`` (zero below it), i.e.
    ``… − d_f (ż_task − v_ref)``. Far from the plane the frame comes down at up to ``v_max``
    faster than the force term alone drives it, and the extra speed fades as ``h/τ`` to zero
    at the plane, so a contact there is made at the force term's speed (``≈ 1.5 |f*| / d_f`` in
    free space) whenever the 10 Hz command that set it came. With ``d_f`` large against the
    axis' mass (``m / d_f`` ≪ τ) the frame follows ``v_ref``; from a height ``h₀`` it reaches
    the plane in about ``τ ln(1 + h₀ / (v_f τ))``, ``v_f`` the force term's speed.

    Args:
        frame: the controlled frame (e.g. the peg tip).
        position_axes: 6 booleans [x, y, z, rx, ry, rz] in task axes; False = force controlled.
        force_gain: k_f [-] (force-error gain on the force axes).
        force_integral_gain: k_fi [1/s].
        force_damping: d_f (6,) or scalar [N·s/m; N·m·s/rad] on the force axes.
        force_integral_limit: bound of ∫(f* − f_meas) [N·s].
        (others): see :class:`CartesianImpedanceTask` (6-D, no mask).
    """

    unit = "m|rad|N"

    def __init__(
        self,
        name: str,
        frame: str,
        *,
        position_axes=(1, 1, 1, 1, 1, 1),
        force_gain=0.5,
        force_integral_gain=2.0,
        force_damping=30.0,
        force_integral_limit=5.0,
        **kwargs,
    ):
        if "mask" in kwargs:
            raise InvalidInput(
                f"task {name!r}: a hybrid task is 6-D; select axes with position_axes"
            )
        super().__init__(name, frame, **kwargs)
        self.task_rotation = np.eye(3)
        self.set_position_axes(position_axes)
        self.force_gain = as_gain(force_gain, 6, "force_gain")
        self.force_integral_gain = as_gain(force_integral_gain, 6, "force_integral_gain")
        self.force_damping = as_gain(force_damping, 6, "force_damping")
        self._force_integral = ClippedIntegral(6, force_integral_limit)
        self.force_target = np.zeros(6)
        self.measured = np.zeros(6)
        self.approach: tuple[float, float, float] | None = None  # (plane, τ, v_max)

    def set_position_axes(self, position_axes) -> None:
        sel = np.asarray(position_axes, dtype=bool)
        if sel.shape != (6,):
            raise InvalidShape(f"task {self.name!r} position_axes", sel.shape, (6,))
        self.selection = sel.astype(float)

    def set_task_rotation(self, rotation_task_to_world) -> None:
        R = np.asarray(rotation_task_to_world, dtype=float)
        if R.shape != (3, 3) or not np.allclose(R.T @ R, np.eye(3), atol=1e-6):
            raise InvalidInput(f"task {self.name!r}: task rotation must be a 3x3 rotation matrix")
        self.task_rotation = R

    def set_force_target(self, wrench_task) -> None:
        """Desired wrench the robot applies on the environment (6,) [N; N·m], task axes."""
        w = self._vector(wrench_task, 6, "force target")
        self.force_target = w

    def set_approach(
        self,
        plane_m: float | None,
        time_constant_s: float = 0.1,
        max_speed_m_s: float = 0.03,
    ) -> None:
        """Turn the approach field (class docstring) on toward the plane ``z_task = plane_m``
        [m], or off with ``plane_m=None``. Nothing changes on an error.

        Raises:
            InvalidInput: a task with local rows, a non-finite plane, a time constant ≤ 0 or
                a negative or non-finite maximum speed (the message names the value).
        """
        if plane_m is None:
            self.approach = None
            return
        if self.local:
            raise InvalidInput(f"task {self.name!r}: the approach field needs world-aligned rows")
        values = {
            "plane_m": plane_m,
            "time_constant_s": time_constant_s,
            "max_speed_m_s": max_speed_m_s,
        }
        for what, value in values.items():
            if not np.isfinite(value):
                raise InvalidInput(
                    f"task {self.name!r} approach: {what} must be finite, got {value}"
                )
        if time_constant_s <= 0.0:
            raise InvalidInput(
                f"task {self.name!r} approach: time_constant_s must be > 0 s, got {time_constant_s}"
            )
        if max_speed_m_s < 0.0:
            raise InvalidInput(
                f"task {self.name!r} approach: max_speed_m_s must be ≥ 0 m/s, got {max_speed_m_s}"
            )
        self.approach = (float(plane_m), float(time_constant_s), float(max_speed_m_s))

    def approach_speed(self) -> float:
        """The approach field's reference speed along task z [m/s] (≤ 0; 0 when off)."""
        if self.approach is None:
            return 0.0
        plane, tau, v_max = self.approach
        position = self.target.translation - self.error[:3]  # world (6-D, world-aligned)
        height = max(float(self.task_rotation[:, 2] @ position) - plane, 0.0)
        return -min(height / tau, v_max)

    def set_measured_wrench(self, wrench_world) -> None:
        """Measured wrench the robot applies on the environment (6,), world axes [N; N·m]."""
        w = self._vector(wrench_world, 6, "measured wrench")
        self.measured = w

    def _new_target(self) -> None:
        """A new goal (``set_target(..., new_target=True)``): both integrals restart. A moving
        reference (``new_target=False``) keeps them."""
        super()._new_target()
        if hasattr(self, "_force_integral"):
            self._force_integral.reset()

    def reset_force_integral(self) -> None:
        """Forget the force integral only (e.g. when a new force target is set)."""
        self._force_integral.reset()

    def _rotation6(self) -> np.ndarray:
        Rt = np.zeros((6, 6))
        Rt[:3, :3] = Rt[3:, 3:] = self.task_rotation
        return Rt

    def law_axes(self) -> np.ndarray:
        """World from task axes, ``blkdiag(R_task, R_task)`` (6×6)."""
        return self._rotation6()

    def _set_law_inertia(self, eigenvalues: np.ndarray, eigenvectors: np.ndarray) -> None:
        # the law works in task axes: Rtᵀ Λ Rt = (Rtᵀ V) diag(λ) (Rtᵀ V)ᵀ
        self.impedance.set_inertia_eig(eigenvalues, self._rotation6().T @ eigenvectors)

    def wrench_command(self, t: float) -> np.ndarray:
        Rt = self._rotation6()
        e_task = Rt.T @ self.error
        ed_task = Rt.T @ self.error_rate
        f_meas = Rt.T @ self.measured
        xdot_task = Rt.T @ (-self.error_rate + self.target_velocity)
        F_pos = self.impedance(t, e_task, ed_task)
        if self.approach is not None:  # the damping acts about v_ref on task z
            xdot_task[2] -= self.approach_speed()
        f_err = self.force_target - f_meas
        f_int = self._force_integral.update(t, f_err * (1.0 - self.selection))
        F_force = (
            self.force_target
            + self.force_gain * f_err
            + self.force_integral_gain * f_int
            - self.force_damping * xdot_task
        )
        S = self.selection
        return Rt @ (S * F_pos + (1.0 - S) * F_force)
