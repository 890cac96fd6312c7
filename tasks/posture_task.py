"""Posture task: hold a subset of joints (by name) at target positions."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from wbc.errors import InvalidInput, InvalidJoint

from .joint_task import JointTask

__all__ = ["PostureTask"]


class PostureTask(JointTask):
    """A :class:`JointTask` with zero target velocity and acceleration, targets set by name.

    Args:
        robot: the :class:`~wbc.robot.RobotModel`.
        joints: names of the joints to hold (default: all actuated joints).
        target: ``{joint: position}`` [rad or m]. Without a target, the task holds the
            configuration it sees at its first tick (a neutral default such as all-zero joints
            is often a singular, stretched-out pose).
        (others): see :class:`~wbc.tasks.base.MotionTask`.
    """

    def __init__(
        self,
        name: str,
        robot,
        *,
        joints: Sequence[str] | None = None,
        target: Mapping[str, float] | None = None,
        **kwargs,
    ):
        super().__init__(name, robot, joints=joints, **kwargs)
        self._hold_first = not target
        if target:
            self.set_target(target)

    def set_target(self, target: Mapping[str, float] | np.ndarray) -> None:
        """Targets as ``{joint: value}`` or an array (k,) in the order of ``self.joints``."""
        if isinstance(target, Mapping):
            new = self.target.copy()
            order = {j: i for i, j in enumerate(self.joints)}
            for j, val in target.items():
                if j not in order:
                    raise InvalidJoint(j, self.joints)
                new[order[j]] = float(val)
        else:
            new = np.asarray(target, dtype=float)
            if new.shape != (self.dim,):
                raise InvalidInput(
                    f"task {self.name!r}: target needs {self.dim} values, got shape {new.shape}"
                )
        self.set_trajectory_point(new)
        self._hold_first = False
        self._new_target()

    def compute(self, state) -> None:
        if self._hold_first:
            self.set_target(state.q[self._iq].copy())
        super().compute(state)
