"""The matched pair every model builder returns: controller model + MuJoCo plant model."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import mujoco

from wbc.robot import RobotModel

__all__ = ["Scene"]


@dataclass
class Scene:
    """A robot built once from one description, for the controller and for the plant.

    Attributes:
        name: model name (as passed to :func:`wbc.models.load`).
        robot: the controller's Pinocchio model.
        mj_model: the MuJoCo model of the whole scene (robot, floor, objects, sensors).
        joint_names: MuJoCo joint names of the robot, in the order of ``robot.joint_names``
            (the same names; the plant bridge checks it).
        frames: role -> Pinocchio frame name, e.g. ``{"fingertip0": "finger_tip_link_0"}``.
        sites: role -> MuJoCo site name for the same roles as ``frames`` (same point).
        objects: role -> MuJoCo body name of a free object (``"cube"``, ``"table"``).
        params: the physical parameters chosen for the scene (masses, clearances, friction,
            contact solref / solimp ...), with units in the key names.
    """

    name: str
    robot: RobotModel
    mj_model: mujoco.MjModel
    joint_names: list[str]
    frames: dict[str, str] = field(default_factory=dict)
    sites: dict[str, str] = field(default_factory=dict)
    objects: dict[str, str] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)

    def make_data(self) -> mujoco.MjData:
        """A fresh ``MjData`` for the plant model."""
        return mujoco.MjData(self.mj_model)
