"""The cuboid's episodes are bit-repeatable from one process to the next.

Level 4 goal 26 reaches, at t = 3.59 s, a grasp QP that daqp fails (a fingertip slid off
the end face it held in a turn; goal 2 did at 3.252 s, condition number ~1e14, until the pivot
stood it up instead of swinging it, 194f1e7).
A proxsuite backup used to solve it with last bits that depend on the memory alignment of its
arrays, so processes whose heaps were laid out differently (here: by their
``PYTHONHASHSEED``) sent different torques from that tick on: with that backup (commit e7b6acc)
this test failed on the development machine with goal 2 (one of the four hash seeds gave
another torque hash; not re-checked with goal 26). Each process hashes the torque of every tick and counts
the ticks on the safe fallback torque, so the test fails if the episode never reaches such a
tick (it would then show nothing about the backup).
"""

from __future__ import annotations

import os
import subprocess
import sys

SCRIPT = """
import hashlib
import numpy as np
from wbc.trifinger.benchmark import goal_set
from wbc.trifinger.episode import EpisodeConfig, make_scene, run_episode

scene = make_scene("cuboid")
task = goal_set(4, 27, half_sizes_m=0.5 * np.array(scene.params["cuboid_size_m"]))[26]
digest = hashlib.sha256()
def on_tick(t, plant, system):
    digest.update(np.ascontiguousarray(system.result.tau, dtype=float).tobytes())
config = EpisodeConfig(object="cuboid", seconds=3.7, stop_when_held=False, record=False)
result = run_episode(task, config, on_tick=on_tick)
print(digest.hexdigest(), result.fallbacks)
"""


def test_cuboid_episode_is_repeatable_across_processes():
    procs = []
    for hash_seed in ("0", "1", "2", "3"):
        env = dict(os.environ, PYTHONHASHSEED=hash_seed)
        procs.append(
            subprocess.Popen(
                [sys.executable, "-c", SCRIPT], env=env, stdout=subprocess.PIPE, text=True
            )
        )
    outputs = [p.communicate(timeout=600)[0].split() for p in procs]
    assert all(p.returncode == 0 for p in procs), outputs
    assert int(outputs[0][1]) > 0, "the episode no longer reaches a tick daqp fails"
    assert all(out == outputs[0] for out in outputs), outputs
