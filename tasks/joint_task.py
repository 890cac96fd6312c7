"""Joint-space trajectory task: position, velocity and acceleration targets for chosen joints."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from wbc.errors import InvalidInput, InvalidJoint

from .base import MotionTask

__all__ = ["JointTask"]


class JointTask(MotionTask):
    """Track ``(q*(t), v*(t), a*(t))`` on a set of actuated joints.

    ``e = q* − q``, ``ė = v* − v``, feedforward ``a*``; the Jacobian is a row selection.

    Args:
        robot: the :class:`~wbc.robot.RobotModel`.
        joints: joint names (default: all actuated joints).
        (others): see :class:`~wbc.tasks.base.MotionTask`.
    """

    unit = "rad"

    def __init__(self, name: str, robot, *, joints: Sequence[str] | None = None, **kwargs):
        names = list(robot.joint_names if joints is None else joints)
        for j in names:
            if j not in robot.joint_names:
                raise InvalidJoint(j, robot.joint_names)
        if len(set(names)) != len(names):
            raise InvalidInput(f"task {name!r}: joints listed twice in {names}")
        super().__init__(name, len(names), **kwargs)
        self.joints = names
        self._iq = np.array([robot.q_index(j) for j in names], dtype=int)
        self._iv = np.array([robot.v_index(j) for j in names], dtype=int)
        J = np.zeros((len(names), robot.nv))
        J[np.arange(len(names)), self._iv] = 1.0
        self.J = J
        self.drift = np.zeros(len(names))
        self.target = robot.neutral()[self._iq]
        self.target_velocity = np.zeros(len(names))
        self.target_acceleration = np.zeros(len(names))

    def _joint_vector(self, value, what: str) -> np.ndarray:
        arr = np.zeros(self.dim) if value is None else np.asarray(value, dtype=float)
        if arr.shape != (self.dim,) or not np.all(np.isfinite(arr)):
            raise InvalidInput(
                f"task {self.name!r}: {what} must be {self.dim} finite numbers (joints "
                f"{self.joints}), got {arr}"
            )
        return arr

    def set_trajectory_point(self, position, velocity=None, acceleration=None) -> None:
        """Targets (k,) in the order of ``self.joints`` [rad, rad/s, rad/s²]."""
        values = (
            self._joint_vector(position, "position"),
            self._joint_vector(velocity, "velocity"),
            self._joint_vector(acceleration, "acceleration"),
        )
        self.target, self.target_velocity, self.target_acceleration = values

    def compute(self, state) -> None:
        self.error = self.target - state.q[self._iq]
        self.error_rate = self.target_velocity - state.v[self._iv]
        self.acceleration_ff = self.target_acceleration
        self.velocity_ff = self.target_velocity
