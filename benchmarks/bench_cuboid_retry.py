"""Solve times of the TriFinger cuboid's grasp QP on one level-4 episode, split by what solved it.

Runs level-4 cuboid goal ``--goal`` (default 59, a training goal: its third finger joins at
7.26 s and from then on daqp fails every tick at the controller's ε, and the regularised retry
solves it) for ``--seconds`` of simulated time. The grasp QP's level-0 solve time
(``result.levels[0].solve_time``: the failed attempts plus the retry) is collected per tick,
in three groups: solved at once, solved by the retry, not solved. It prints and, with
``--json``, writes the count, median, p99 and maximum of each [ms].

    python benchmarks/bench_cuboid_retry.py --json /tmp/retry.json

The times depend on daqp's iteration limit (``wbc.trifinger.controller.DAQP_ITER_LIMIT``;
``--iter-limit N`` for another).
Run it on an idle machine: other processes on the cores move the tails.
"""

from __future__ import annotations

import argparse
import json
import platform
from importlib import metadata

import numpy as np

from wbc.errors import InvalidInput
from wbc.trifinger import controller as trifinger_controller
from wbc.trifinger.benchmark import goal_set
from wbc.trifinger.episode import EpisodeConfig, make_scene, run_episode

GOALS = 60  # the level-4 cuboid goal set of the benchmark tables


def _stats(times_s: list[float]) -> dict[str, float | int | None]:
    if not times_s:
        return {"ticks": 0, "median_ms": None, "p99_ms": None, "max_ms": None}
    t = 1e3 * np.asarray(times_s)
    return {
        "ticks": int(t.size),
        "median_ms": float(np.median(t)),
        "p99_ms": float(np.percentile(t, 99)),
        "max_ms": float(t.max()),
    }


def run(goal: int, seconds: float, iter_limit: int | None = None) -> dict:
    """The three groups' statistics (see the module) for one episode; ``iter_limit``
    replaces daqp's iteration limit (``DAQP_ITER_LIMIT``) for this run."""
    if not 0 <= goal < GOALS:
        raise InvalidInput(f"goal must be in [0, {GOALS - 1}], got {goal!r}")
    if not (np.isfinite(seconds) and seconds > 0):
        raise InvalidInput(f"seconds must be a finite number > 0, got {seconds!r}")
    if iter_limit is not None and not (isinstance(iter_limit, int) and iter_limit >= 1):
        raise InvalidInput(f"iter_limit must be an integer >= 1, got {iter_limit!r}")
    default_limit = trifinger_controller.DAQP_ITER_LIMIT
    if iter_limit is not None:
        trifinger_controller.DAQP_ITER_LIMIT = iter_limit
    try:
        return _run(goal, seconds)
    finally:
        trifinger_controller.DAQP_ITER_LIMIT = default_limit


def _run(goal: int, seconds: float) -> dict:
    groups: dict[str, list[float]] = {"solved": [], "retried": [], "failed": []}

    def on_tick(t, plant, system):
        result = system.result
        if result is None or not result.levels:
            return
        level = result.levels[0]
        if not level.found:
            groups["failed"].append(level.solve_time)
        elif level.retried:
            groups["retried"].append(level.solve_time)
        else:
            groups["solved"].append(level.solve_time)

    half = 0.5 * np.array(make_scene("cuboid").params["cuboid_size_m"])  # as the example
    task = goal_set(4, GOALS, half_sizes_m=half)[goal]
    config = EpisodeConfig(object="cuboid", seconds=seconds, stop_when_held=False, record=False)
    episode = run_episode(task, config, on_tick=on_tick)
    return {
        "goal": goal,
        "seconds": seconds,
        "daqp_iter_limit": trifinger_controller.DAQP_ITER_LIMIT,
        "cost": float(episode.cost),
        "events": list(episode.events),
        **{name: _stats(times) for name, times in groups.items()},
        "environment": {
            "python": platform.python_version(),
            **{p: metadata.version(p) for p in ("numpy", "pin", "daqp", "qpsolvers", "mujoco")},
        },
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--goal", type=int, default=59, help="level-4 cuboid goal (0-59)")
    parser.add_argument("--seconds", type=float, default=15.0, help="episode length [s]")
    parser.add_argument("--iter-limit", type=int, help="daqp's iteration limit for this run")
    parser.add_argument("--json", help="write the result here")
    args = parser.parse_args(argv)
    out = run(args.goal, args.seconds, args.iter_limit)
    print(f"goal {out['goal']}, {out['seconds']} s, daqp limit {out['daqp_iter_limit']}")
    print(f"{'ticks':>10} {'count':>7} {'median ms':>10} {'p99 ms':>8} {'max ms':>8}")
    for name in ("solved", "retried", "failed"):
        s = out[name]
        if s["ticks"]:
            print(
                f"{name:>10} {s['ticks']:7d} {s['median_ms']:10.3f} {s['p99_ms']:8.3f} "
                f"{s['max_ms']:8.3f}"
            )
        else:
            print(f"{name:>10} {0:7d}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
