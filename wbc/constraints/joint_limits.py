"""Joint position and velocity limits, as acceleration (or velocity) bounds.

Inverse dynamics: the bound on ``q̈`` keeps the joint able to stop before its position limit
with a braking deceleration ``a_brake``, and keeps the next velocity within the velocity limit:

.. math::
    v_{allowed}(d) = \\min(v_{max}, \\sqrt{2 a_{brake} d}), \\quad
    q̈ \\le (v_{allowed}(d^+) − v) / dt, \\quad q̈ \\le (q_{max} − q − v\\,dt) / dt²

with ``d⁺`` the distance to the limit after one step at the current velocity, and the mirror
image below. Because the bound is on the state one step ahead, it holds in closed loop.

Velocity IK: ``(q_min − q)/dt <= v <= (q_max − q)/dt`` and ``|v| <= v_max``.
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidInput
from ..formulation import Formulation, Layout
from ..robot import RobotModel
from .base import Constraint

__all__ = ["JointLimits"]


class JointLimits(Constraint):
    """Position and velocity limits of the actuated joints.

    Args:
        robot: the model (limits from its description; infinite limits are skipped).
        braking_acceleration: deceleration [rad/s² or m/s²] assumed available near a limit.
        margin: distance kept from the position limits [rad or m].
    """

    name = "joint_limits"

    def __init__(
        self, robot: RobotModel, *, braking_acceleration: float = 20.0, margin: float = 0.0
    ):
        if not braking_acceleration > 0:
            raise InvalidInput(f"braking_acceleration must be > 0, got {braking_acceleration}")
        if not margin >= 0:
            raise InvalidInput(f"margin must be >= 0, got {margin}")
        self.q_lower = robot.position_lower + margin
        self.q_upper = robot.position_upper - margin
        bad = ~(
            np.isfinite(self.q_lower) & np.isfinite(self.q_upper) & (self.q_upper > self.q_lower)
        )
        self.q_lower[bad], self.q_upper[bad] = -np.inf, np.inf
        v_lim = robot.velocity_limit.copy()
        v_lim[~(v_lim > 0)] = np.inf
        self.v_limit = v_lim
        self.a_brake = float(braking_acceleration)
        self._act_q = robot.q_joints
        self._act_v = robot.v_joints
        self._rows = np.arange(robot.na)
        self._cols = robot.actuated_v

    def n_in(self, layout: Layout) -> int:
        return len(self._rows)

    def init(self, layout, E, e, C, lower, upper) -> None:
        C[self._rows, self._cols] = 1.0

    def bounds(self, q: np.ndarray, v: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Acceleration bounds (na,), (na,) for the actuated joints at (q, v).

        Infinite limits give infinite bounds (no NaN can arise: distances are clamped at 0).
        """
        qa, va = q[self._act_q], v[self._act_v]
        q_next = va * dt
        q_next += qa
        d_up = self.q_upper - q_next  # distance to the limits after one step at v
        d_lo = q_next - self.q_lower
        # fastest speed from which a_brake stops the joint at the limit (0 past it)
        v_up = np.sqrt(np.maximum(d_up, 0.0) * (2.0 * self.a_brake))
        v_lo = np.sqrt(np.maximum(d_lo, 0.0) * (2.0 * self.a_brake))
        np.minimum(v_up, self.v_limit, out=v_up)
        np.minimum(v_lo, self.v_limit, out=v_lo)
        inv_dt = 1.0 / dt
        upper = np.minimum((v_up - va) * inv_dt, d_up * (inv_dt * inv_dt))
        lower = np.maximum((-v_lo - va) * inv_dt, d_lo * -(inv_dt * inv_dt))
        # past a limit both sides can cross; keep the box non-empty, pushing back inside
        np.minimum(lower, upper, out=lower)
        return lower, upper

    def fill(self, ctx, E, e, C, lower, upper):
        state, dt = ctx.state, ctx.dt
        if ctx.layout.formulation is Formulation.INVERSE_DYNAMICS:
            lower[:], upper[:] = self.bounds(state.q, state.v, dt)
        else:
            qa = state.q[self._act_q]
            np.maximum((self.q_lower - qa) / dt, -self.v_limit, out=lower)
            np.minimum((self.q_upper - qa) / dt, self.v_limit, out=upper)
