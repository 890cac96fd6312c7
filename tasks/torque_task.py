"""Torque regularisation: the joint torques, which are affine in x, toward a reference."""

from __future__ import annotations

import numpy as np

from wbc.formulation import Formulation

from .base import Task

__all__ = ["TorqueTask"]


class TorqueTask(Task):
    """``τ(x) = S (M q̈ + h − J_cᵀ λ) = τ*`` [N·m]; small weight for torque minimisation.

    Args:
        robot: the :class:`~wbc.robot.RobotModel`.
        target: τ* (na,) [N·m or N], default zero.
    """

    unit = "N·m"

    def __init__(self, name: str, robot, *, target=None, weight=1e-4):
        super().__init__(name, robot.na, weight=weight)
        self._act = robot.v_joints
        self.target = np.zeros(robot.na)
        if target is not None:
            self.set_target(target)

    def set_target(self, tau) -> None:
        t = self._vector(tau, self.dim, "torque target")
        self.target = t

    def supports(self, formulation: Formulation) -> bool:
        return formulation is Formulation.INVERSE_DYNAMICS

    def fill(self, ctx, A, b) -> None:
        state, nv, a = ctx.state, ctx.layout.nv, self._act
        A[:, :nv] = state.M[a]
        if ctx.layout.n_forces:
            np.negative(ctx.contact_jacobian[:, a].T, out=A[:, nv:])
        np.subtract(self.target, state.h[a], out=b)
