"""Helpers for the TriFinger tests."""

from __future__ import annotations

import numpy as np


def cuboid_system(level: int, goal: int):
    """A TriFingerSystem for a cuboid task, its estimate at the start pose (home posture)."""
    from wbc.models.trifinger import HOME_CONFIGURATION
    from wbc.trifinger.benchmark import goal_set
    from wbc.trifinger.episode import make_scene
    from wbc.trifinger.fsm import TriFingerSystem

    scene = make_scene("cuboid")
    half = 0.5 * np.array(scene.params["cuboid_size_m"])
    task = goal_set(level, goal + 1, half_sizes_m=half)[goal]
    system = TriFingerSystem(scene, task.goal, level)
    camera = (task.start.position.copy(), task.start.quaternion.copy(), 0.0)
    system.estimator.update(0.0, camera, system.home_tips, np.zeros((3, 3)))
    system._q = HOME_CONFIGURATION.copy()
    system._reach_now = system._reach_fn()
    return system, task, half
