"""Joint position and velocity limits, as acceleration (or velocity) bounds.

Inverse dynamics: the bound on ``q̈`` keeps the next velocity ``v⁺ = v + q̈ dt`` below the speed
allowed at the distance ``d`` to the limit:

.. math::
    v_{allowed}(d) = \\min(v_{max}, \\sqrt{2 a_{brake} d}, d / dt), \\qquad
    q̈ \\le (v_{allowed}(d) − v) / dt

and the mirror image below. ``d/dt`` means the next step (``q⁺ = q + v⁺ dt``, semi-implicit
Euler as in MuJoCo) never crosses the limit; ``sqrt(2 a d)`` makes the joint brake smoothly.
Past a limit the bound only asks the joint to stop (never to jump back in one step), and the
box always contains ``v⁺ = 0``, so it can never be empty.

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
        braking_acceleration: deceleration [rad/s² or m/s²] of the smooth braking envelope.
        max_deceleration: the largest deceleration [rad/s² or m/s²] asked of a joint that is
            already faster than the envelope allows (the hard one-step bound still holds).
        margin: distance kept from the position limits [rad or m].
    """

    name = "joint_limits"

    def __init__(
        self,
        robot: RobotModel,
        *,
        braking_acceleration: float = 20.0,
        max_deceleration: float = 200.0,
        margin: float = 0.0,
    ):
        if not braking_acceleration > 0:
            raise InvalidInput(f"braking_acceleration must be > 0, got {braking_acceleration}")
        if not max_deceleration >= braking_acceleration:
            raise InvalidInput(
                f"max_deceleration must be >= braking_acceleration ({braking_acceleration}), "
                f"got {max_deceleration}"
            )
        self.max_deceleration = float(max_deceleration)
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
        self._limits = np.concatenate((self.q_upper, self.q_lower))
        self._signs = np.concatenate((np.ones(robot.na), -np.ones(robot.na)))
        self._v_limit2 = np.concatenate((self.v_limit, self.v_limit))
        self._d = np.empty(2 * robot.na)

    def n_in(self, layout: Layout) -> int:
        return len(self._rows)

    def init(self, layout, E, e, C, lower, upper) -> None:
        C[self._rows, self._cols] = 1.0

    def bounds(self, q: np.ndarray, v: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Acceleration bounds ``(lower (na,), upper (na,))`` of the actuated joints at (q, v)."""
        qa, va = q[self._act_q], v[self._act_v]
        n = len(qa)
        d = self._d  # (2 na,): distances to the upper limits, then to the lower ones (0 past)
        np.subtract(self._limits, np.concatenate((qa, qa)), out=d)
        d *= self._signs
        np.maximum(d, 0.0, out=d)
        inv_dt = 1.0 / dt
        # hard: the next step may not cross the position limit (v⁺ <= d / dt)
        hard = d * inv_dt
        # soft: brake smoothly, v⁺ <= sqrt(2 a_brake d), and respect the velocity limit; a
        # state already outside (too fast) is asked for at most max_deceleration, never an
        # impossible one-step stop
        soft = np.minimum(np.sqrt(d * (2.0 * self.a_brake)), self._v_limit2)
        v2 = np.concatenate((va, -va))  # speed toward each limit
        bound = np.minimum(
            (hard - v2) * inv_dt, np.maximum((soft - v2) * inv_dt, -self.max_deceleration)
        )
        # the box never empties: v⁺ = 0 satisfies both sides whenever |v| allows it, and
        # each side's bound is at least −max(max_deceleration, |v| / dt)
        upper = bound[:n]
        lower = -bound[n:]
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
