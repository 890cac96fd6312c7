"""Generalised-momentum disturbance observer (De Luca / Haddadin).

For a fixed-base robot ``M(q) v̇ + C(q, v) v + g(q) = τ + τ_d`` the generalised momentum
``p = M(q) v`` obeys ``ṗ = τ + τ_d + Cᵀ(q, v) v − g(q)`` (``Ṁ = C + Cᵀ``). The observer

.. math::

    r = K_O \\Big(p − p_0 − \\int_0^t (τ + Cᵀ v − g + r)\\, ds\\Big)

needs no acceleration; each of its components is a first-order low-pass of the disturbance
``τ_d`` (the joint torque the model does not explain: friction, contact, model errors)
with bandwidth ``K_O`` [1/s]: ``ṙ = K_O (τ_d − r)``. Pass every torque you know in ``tau``
(the applied motor torque, plus ``Jᵀ w`` of a measured external wrench ``w``) and ``r``
estimates what is left (e.g. the joint friction).

Discretisation: forward Euler at the update period ``dt``; ``tau`` is the torque held over the
last period, the bias terms ``Cᵀ v − g`` are those of the previous state (what the plant
integrated). The estimate is stable for ``K_O dt < 1`` (refused otherwise).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .errors import InvalidInput, InvalidShape

__all__ = ["MomentumObserver"]


class MomentumObserver:
    """Joint-space momentum observer of the unmodelled torque ``τ_d`` (robot.nv,) [N·m].

    Args:
        model: the Pinocchio model of a fixed-base robot (``nq == nv``-sized joints or not:
            ``q`` is a configuration of ``model``, ``v`` its velocity).
        gain: observer bandwidth ``K_O`` [1/s], > 0 (scalar or (nv,) per joint).

    Attributes:
        r: the current estimate (nv,) [N·m] (zero after :meth:`reset`).

    Raises:
        InvalidInput: a gain that is not finite and > 0.
    """

    def __init__(self, model: pin.Model, gain=50.0):
        gain_arr = np.broadcast_to(np.asarray(gain, dtype=float), (model.nv,)).copy()
        if not np.all(np.isfinite(gain_arr) & (gain_arr > 0)):
            raise InvalidInput(f"gain must be finite and > 0 [1/s], got {gain!r}")
        self.model = model
        self.data = model.createData()
        self.gain = gain_arr
        self.r = np.zeros(model.nv)
        self._integral = np.zeros(model.nv)
        self._p0 = np.zeros(model.nv)
        self._bias = np.zeros(model.nv)  # Cᵀ v − g at the previous state
        self._ready = False

    def _check(self, q, v) -> tuple[np.ndarray, np.ndarray]:
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        if q.shape != (self.model.nq,):
            raise InvalidShape("q", q.shape, (self.model.nq,))
        if v.shape != (self.model.nv,):
            raise InvalidShape("v", v.shape, (self.model.nv,))
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            raise InvalidInput(f"q and v must be finite, got q={q}, v={v}")
        return q, v

    def _momentum_and_bias(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``p = M v`` (returned) and the bias ``Cᵀ v − g`` (stored) at ``(q, v)``."""
        model, data = self.model, self.data
        mass = pin.crba(model, data, q)
        mass = np.triu(mass) + np.triu(mass, 1).T  # crba fills the upper triangle
        coriolis = pin.computeCoriolisMatrix(model, data, q, v)
        gravity = pin.computeGeneralizedGravity(model, data, q)
        self._bias = coriolis.T @ v - gravity
        return mass @ v

    def reset(self, q, v) -> None:
        """Start at ``(q, v)`` [rad, rad/s] with a zero estimate.

        Raises:
            InvalidShape, InvalidInput: ``q`` / ``v`` of the wrong size or not finite.
        """
        q, v = self._check(q, v)
        self._p0 = self._momentum_and_bias(q, v)
        self._integral[:] = 0.0
        self.r = np.zeros(self.model.nv)
        self._ready = True

    def update(self, q, v, tau, dt: float) -> np.ndarray:
        """Advance one period and return the estimate ``r`` (nv,) [N·m].

        Args:
            q, v: the state now [rad, rad/s].
            tau: the known joint torque (nv,) [N·m] held since the previous update (motor
                torque, plus ``Jᵀ w`` of any measured external wrench).
            dt: the period [s] since the previous update (``gain · dt < 1``).

        Raises:
            InvalidShape, InvalidInput: bad sizes, non-finite values, ``dt`` not > 0 or too
                large for the gain; nothing is changed then. :meth:`reset` is implied on the
                first call.
        """
        q, v = self._check(q, v)
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (self.model.nv,):
            raise InvalidShape("tau", tau.shape, (self.model.nv,))
        if not np.all(np.isfinite(tau)):
            raise InvalidInput(f"tau must be finite, got {tau}")
        if not (np.isfinite(dt) and dt > 0 and np.all(self.gain * dt < 1.0)):
            raise InvalidInput(
                f"dt must be > 0 [s] with gain * dt < 1 (gain {self.gain.max()} 1/s), got {dt!r}"
            )
        if not self._ready:
            self.reset(q, v)
            return self.r.copy()
        self._integral += (tau + self._bias + self.r) * dt
        momentum = self._momentum_and_bias(q, v)
        self.r = self.gain * (momentum - self._p0 - self._integral)
        return self.r.copy()
