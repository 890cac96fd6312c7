"""The "move cube" benchmark of the Real Robot Challenge, as ``trifinger_simulation`` defines it.

Levels (goal sampling):

* 1: random x, y in the arena disk of radius ``0.195 − 0.065·√3/2`` m, on the table
  (z = 0.0325 m), orientation ignored;
* 2: fixed (0, 0, 0.0825) m, orientation ignored;
* 3: random x, y and z ~ U(0.0325, 0.1) m, orientation ignored;
* 4: random x, y, z ~ U(0.0563, 0.1) m and a uniformly random orientation.

Cost (lower is better, in [0, 1]): levels 1-3 ``(xy_dist / 0.39 + z_dist / 0.1) / 2``; level 4
``(position term + rotation_angle / π) / 2``. Success: position error < 1 cm (level 4 also
rotation error < 0.2 rad).

The object starts at a random pose on the table (random x, y in the same disk, random yaw).
Goals and starts are drawn from seeded generators: :func:`goal_set` gives fixed, distinct
evaluation and training sets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wbc.errors import InvalidInput

__all__ = [
    "LEVELS",
    "ARENA_RADIUS_M",
    "CUBE_HALF_WIDTH_M",
    "GOAL_RADIUS_M",
    "MAX_HEIGHT_M",
    "TARGET_COST",
    "PUBLISHED_COST",
    "Pose",
    "Task",
    "sample_goal",
    "sample_start",
    "goal_set",
    "position_cost",
    "rotation_angle",
    "cost",
    "success",
]

LEVELS = (1, 2, 3, 4)
ARENA_RADIUS_M = 0.195
CUBE_HALF_WIDTH_M = 0.0325
CUBE_3D_RADIUS_M = 0.065 * math.sqrt(3.0) / 2.0
#: radius of the disk the goal / start x, y are drawn from [m]
GOAL_RADIUS_M = ARENA_RADIUS_M - CUBE_3D_RADIUS_M
#: range of the z part of the cost [m]
MAX_HEIGHT_M = 0.1
#: range of the xy part of the cost [m] (the arena diameter)
XY_RANGE_M = 2.0 * ARENA_RADIUS_M
#: the project's goal per level (last-step cost, ideal camera)
TARGET_COST = {1: 0.005, 2: 0.001, 3: 0.002, 4: 0.05}
#: the published last-step cost of the superposition approach (simulation)
PUBLISHED_COST = {1: 0.0158, 2: 0.001, 3: 0.002, 4: 0.209}
SUCCESS_POSITION_M = 0.01
SUCCESS_ROTATION_RAD = 0.2


@dataclass(frozen=True)
class Pose:
    """Object pose: position (3,) [m] and unit quaternion (4,) wxyz, world frame."""

    position: np.ndarray
    quaternion: np.ndarray


@dataclass(frozen=True)
class Task:
    """One benchmark episode: level, start pose and goal pose."""

    level: int
    start: Pose
    goal: Pose


def _check_level(level: int) -> int:
    if level not in LEVELS:
        raise InvalidInput(f"unknown level {level!r}; valid levels: {list(LEVELS)}")
    return int(level)


def _random_xy(rng: np.random.Generator) -> np.ndarray:
    radius = GOAL_RADIUS_M * math.sqrt(rng.uniform())
    theta = rng.uniform(0.0, 2.0 * math.pi)
    return np.array([radius * math.cos(theta), radius * math.sin(theta)])


def _yaw_quaternion(yaw_rad: float) -> np.ndarray:
    return np.array([math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2)])


def _random_quaternion(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random unit quaternion wxyz (normalised 4-D Gaussian), w >= 0."""
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def sample_goal(
    level: int, rng: np.random.Generator, half_sizes_m: np.ndarray | None = None
) -> Pose:
    """A goal pose of ``level`` (the orientation is identity where the level ignores it).

    Args:
        level: 1-4.
        rng: the random generator.
        half_sizes_m: object half sizes [m] (default the cube): "on the table" is its half
            height (the smallest half size), the level-4 minimum height its half diagonal.
    """
    level = _check_level(level)
    half = np.full(3, CUBE_HALF_WIDTH_M) if half_sizes_m is None else np.asarray(half_sizes_m)
    on_table = float(np.min(half))
    identity = np.array([1.0, 0.0, 0.0, 0.0])
    if level == 2:
        return Pose(np.array([0.0, 0.0, 0.0825]), identity)
    xy = _random_xy(rng)
    if level == 1:
        return Pose(np.r_[xy, on_table], identity)
    if level == 3:
        return Pose(np.r_[xy, rng.uniform(on_table, MAX_HEIGHT_M)], identity)
    z = rng.uniform(float(np.linalg.norm(half)), MAX_HEIGHT_M)
    return Pose(np.r_[xy, z], _random_quaternion(rng))


def sample_start(rng: np.random.Generator, half_height_m: float = CUBE_HALF_WIDTH_M) -> Pose:
    """A random start pose on the table: x, y in the goal disk, random yaw."""
    xy = _random_xy(rng)
    return Pose(np.r_[xy, half_height_m], _yaw_quaternion(rng.uniform(0.0, 2.0 * math.pi)))


def goal_set(
    level: int,
    n: int,
    *,
    split: str = "eval",
    half_sizes_m: np.ndarray | None = None,
) -> list[Task]:
    """``n`` fixed-seed tasks (start + goal) of ``level``.

    Args:
        level: benchmark level (1-4).
        n: number of tasks.
        split: ``"eval"`` (the evaluation goals) or ``"train"`` (tuning goals, a distinct
            seed stream).
        half_sizes_m: object half sizes [m] (default the cube; see :func:`sample_goal`).
    """
    level = _check_level(level)
    splits = {"eval": 0, "train": 1}
    if split not in splits:
        raise InvalidInput(f"unknown split {split!r}; valid splits: {list(splits)}")
    if int(n) != n or n < 1:
        raise InvalidInput(f"n must be a positive integer, got {n!r}")
    tasks = []
    for i in range(int(n)):
        rng = np.random.default_rng([2020, level, splits[split], i])
        goal = sample_goal(level, rng, half_sizes_m)
        half = CUBE_HALF_WIDTH_M if half_sizes_m is None else float(np.min(half_sizes_m))
        start = sample_start(rng, half)
        tasks.append(Task(level, start, goal))
    return tasks


def position_cost(position: np.ndarray, goal_position: np.ndarray) -> float:
    """``(xy_dist / 0.39 + z_dist / 0.1) / 2`` [-]."""
    d = np.asarray(position, dtype=float) - np.asarray(goal_position, dtype=float)
    return 0.5 * (math.hypot(d[0], d[1]) / XY_RANGE_M + abs(d[2]) / MAX_HEIGHT_M)


def rotation_angle(quat_a: np.ndarray, quat_b: np.ndarray) -> float:
    """Angle [rad] of the rotation between two unit quaternions (wxyz), in [0, π]."""
    dot = abs(float(np.dot(quat_a, quat_b)) / (np.linalg.norm(quat_a) * np.linalg.norm(quat_b)))
    return 2.0 * math.acos(min(1.0, dot))


def cost(level: int, pose: Pose, goal: Pose) -> float:
    """The benchmark cost of ``pose`` for ``goal`` at ``level`` (see the module docstring)."""
    level = _check_level(level)
    c = position_cost(pose.position, goal.position)
    if level == 4:
        c = 0.5 * (c + rotation_angle(pose.quaternion, goal.quaternion) / math.pi)
    return c


def success(level: int, pose: Pose, goal: Pose) -> bool:
    """Position error < 1 cm (and for level 4 rotation error < 0.2 rad)."""
    level = _check_level(level)
    ok = float(np.linalg.norm(pose.position - goal.position)) < SUCCESS_POSITION_M
    if level == 4:
        ok = ok and rotation_angle(pose.quaternion, goal.quaternion) < SUCCESS_ROTATION_RAD
    return ok
