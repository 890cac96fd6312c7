"""Small robots for the core tests (imported by test files; not a test module)."""

from __future__ import annotations

from functools import cache

import numpy as np

from wbc.models.assets import example_robot_data_dir, fingers_dir
from wbc.robot import RobotModel

PANDA_FINGERS_LOCKED = {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}


@cache
def panda() -> RobotModel:
    """7-DoF Panda (fingers locked), fixed base."""
    path = example_robot_data_dir() / "panda_description" / "urdf" / "panda.urdf"
    return RobotModel.from_urdf(path, locked_joints=PANDA_FINGERS_LOCKED)


@cache
def trifinger() -> RobotModel:
    return RobotModel.from_urdf(fingers_dir() / "urdf" / "pro" / "trifingerpro.urdf")


@cache
def humanoid_scene():
    from wbc.models.humanoid import build_humanoid

    return build_humanoid(table=False)


def panda_q(rng: np.random.Generator | None = None) -> np.ndarray:
    """A well-conditioned Panda configuration, optionally perturbed."""
    q = np.array([0.0, -0.3, 0.0, -2.0, 0.0, 1.8, 0.8])
    if rng is not None:
        q = q + rng.uniform(-0.3, 0.3, 7)
    return q
