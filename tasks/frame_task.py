"""Frame pose task: position, orientation or both, with a per-axis mask, world or local axes."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from wbc.errors import InvalidInput, InvalidShape
from wbc.state import Reference

from .base import MotionTask

__all__ = ["FrameTask"]


class FrameTask(MotionTask):
    """Drive a frame to a target pose ``transform_target_to_world``.

    Rows (6 before masking) are [linear; angular], expressed in world-aligned axes or, with
    ``local=True``, in the frame's own axes (taken at the current tick). The error is
    ``e = [p* − p; log3(R* Rᵀ)]`` (world) and the error rate ``ė = v* − J v``; the Jacobian is
    the frame Jacobian (LOCAL_WORLD_ALIGNED, rotated into local axes if asked), and the drift
    its classical acceleration at ``q̈ = 0``.

    Args:
        frame: Pinocchio frame name.
        mask: 6 booleans (or 0/1) choosing the axes [x, y, z, rx, ry, rz] that are controlled.
            ``FrameTask.position(...)`` and ``FrameTask.orientation(...)`` are shortcuts.
        local: express the rows in the frame's axes instead of the world's.
        (others): see :class:`~wbc.tasks.base.MotionTask`; kp per controlled axis [1/s²].
    """

    unit = "m|rad"

    def __init__(
        self, name: str, frame: str, *, mask=(1, 1, 1, 1, 1, 1), local: bool = False, **kwargs
    ):
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (6,):
            raise InvalidShape(f"task {name!r} mask", mask.shape, (6,))
        if not mask.any():
            raise InvalidInput(f"task {name!r}: the mask selects no axis")
        self.mask = mask
        self.rows = np.flatnonzero(mask)
        # contiguous masks (all, position, orientation) select by slice: views, no copies
        contiguous = self.rows[-1] - self.rows[0] + 1 == len(self.rows)
        self._select = slice(self.rows[0], self.rows[-1] + 1) if contiguous else self.rows
        self._needs_rotation = bool(mask[3:].any())
        super().__init__(name, int(mask.sum()), **kwargs)
        self.frame = frame
        self.local = bool(local)
        self.target = pin.SE3.Identity()
        self.target_velocity = np.zeros(6)  #: [m/s; rad/s] world-aligned
        self.target_acceleration = np.zeros(6)  #: [m/s²; rad/s²] world-aligned
        if mask[:3].all() and not mask[3:].any():
            self.unit = "m"
        elif mask[3:].all() and not mask[:3].any():
            self.unit = "rad"

    @classmethod
    def position(cls, name: str, frame: str, **kwargs) -> FrameTask:
        """Position-only task (3 rows)."""
        return cls(name, frame, mask=(1, 1, 1, 0, 0, 0), **kwargs)

    @classmethod
    def orientation(cls, name: str, frame: str, **kwargs) -> FrameTask:
        """Orientation-only task (3 rows)."""
        return cls(name, frame, mask=(0, 0, 0, 1, 1, 1), **kwargs)

    def set_target(
        self,
        transform_target_to_world: pin.SE3,
        velocity=None,
        acceleration=None,
        *,
        new_target: bool = True,
    ) -> None:
        """Set the target pose, and optionally its twist / acceleration (6,) world-aligned.

        Args:
            new_target: a new goal: the task controller forgets its integral. Pass False for
                the next point of a moving reference (a trajectory), which keeps it.
        """
        if not isinstance(transform_target_to_world, pin.SE3):
            raise InvalidInput(f"task {self.name!r}: target must be a pinocchio.SE3")
        velocity6 = self._vec6(velocity, "velocity")
        acceleration6 = self._vec6(acceleration, "acceleration")
        self.target = transform_target_to_world.copy()
        self.target_velocity = velocity6
        self.target_acceleration = acceleration6
        if new_target:
            self._new_target()

    def set_position_target(
        self, position, velocity=None, acceleration=None, *, new_target: bool = True
    ) -> None:
        """Set only the target position (3,) [m] (orientation target unchanged); see
        :meth:`set_target` for ``new_target``."""
        p = self._vector(position, 3, "position")
        target = self.target.copy()
        target.translation = p
        v6 = np.zeros(6) if velocity is None else np.r_[np.asarray(velocity, float), 0, 0, 0]
        a6 = (
            np.zeros(6) if acceleration is None else np.r_[np.asarray(acceleration, float), 0, 0, 0]
        )
        self.set_target(target, v6, a6, new_target=new_target)

    def _vec6(self, value, what):
        if value is None:
            return np.zeros(6)
        return self._vector(value, 6, f"target {what}")

    def compute(self, state) -> None:
        J6 = state.jacobian(self.frame, Reference.LOCAL_WORLD_ALIGNED)
        a6 = state.drift(self.frame, Reference.LOCAL_WORLD_ALIGNED)
        pose = state.placement(self.frame)
        R = pose.rotation
        e6 = np.zeros(6)
        np.subtract(self.target.translation, pose.translation, out=e6[:3])
        if self._needs_rotation or self.local:
            e6[3:] = pin.log3(self.target.rotation @ R.T)
        twist = J6 @ state.v
        ed6 = self.target_velocity - twist
        ff6 = self.target_acceleration
        if self.local:
            rot = np.zeros((6, 6))
            rot[:3, :3] = rot[3:, 3:] = R.T
            J6, a6, e6, ed6, ff6 = rot @ J6, rot @ a6, rot @ e6, rot @ ed6, rot @ ff6
            vff6 = ed6 + rot @ twist
        else:
            vff6 = self.target_velocity
        r = self._select
        self.J = J6[r]
        self.drift = a6[r]
        self.error = e6[r]
        self.error_rate = ed6[r]
        self.acceleration_ff = ff6[r]
        self.velocity_ff = vff6[r]
