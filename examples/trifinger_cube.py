"""TriFinger "move cube" benchmark: run episodes of a level and print the result table.

    python examples/trifinger_cube.py --level 3 --episodes 1
    wbc demo trifinger --level 3 --episodes 5 --grasp superposition --json out.json

Each episode: the object starts at a random pose on the table, the goal is drawn as the Real
Robot Challenge level defines it (fixed seeds: episode k of a level is always the same task).
By default an episode stops once the goal is held (cost <= the level's target) for 0.5 s, or
after ``--episode-seconds``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from wbc.bench import environment
from wbc.errors import InvalidInput
from wbc.trifinger.benchmark import LEVELS, PUBLISHED_COST, TARGET_COST, goal_set
from wbc.trifinger.controller import Gains, GraspMode
from wbc.trifinger.episode import EpisodeConfig, make_scene, run_episode, run_episodes
from wbc.trifinger.fsm import ROTATION_STRATEGIES, STATES
from wbc.trifinger.grasp import is_elongated


def _progress(items, label: str, total: int):
    """``items`` as they come, with a progress bar (tqdm if installed) on stderr."""
    try:
        from tqdm import tqdm
    except ImportError:
        tqdm = None
    if tqdm is not None:
        yield from tqdm(items, desc=label, total=total, leave=False)
        return
    for k, item in enumerate(items):
        print(f"\r{label}: {k}/{total}", end="", file=sys.stderr, flush=True)
        yield item
    print(f"\r{label}: {total}/{total}", file=sys.stderr)


def _filmed(args, level: int, k: int, task, config: EpisodeConfig):
    """One episode in this process, filmed if it is the first of the first level and
    ``--video`` is given; (result, wall time [s])."""
    film = args.video is not None and level == args.level[0] and k == 0
    video = _LazyVideo(args.video) if film else None
    t0 = time.perf_counter()
    result = run_episode(task, config, on_tick=video)
    wall_s = time.perf_counter() - t0
    if video is not None:
        print(f"video: {video.close()}")
    return result, wall_s


def _plots(directory: Path, level: int, k: int, result, mu: float) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no plots (pip install wbc[plots])")
        return
    directory.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    axes[0].semilogy(result.times, np.maximum(result.costs, 1e-6))
    axes[0].axhline(TARGET_COST[level], ls="--", c="k", label="target")
    axes[0].set_ylabel("cost [-]")
    axes[0].legend()
    for i in range(3):
        axes[1].plot(result.times, result.normal_forces[:, i], label=f"finger {i} f_n")
        axes[1].plot(
            result.times, result.friction_ratio[:, i], ls=":", label=f"finger {i} |f_t|/(mu f_n)"
        )
    axes[1].axhline(1.0, c="k", ls="--")
    axes[1].set_ylabel(f"QP contact force [N] / cone use (mu={mu})")
    axes[1].legend(fontsize=7)
    axes[2].plot(result.times, result.states)
    axes[2].set_yticks(range(len(STATES)), STATES)
    axes[2].set_xlabel("t [s]")
    fig.tight_layout()
    path = directory / f"trifinger_L{level}_ep{k}.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    print(f"plot: {path}")


class _LazyVideo:
    """An ``on_tick`` hook that films the episode (the plant exists only once it runs)."""

    def __init__(self, path: Path):
        os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering
        self.path = path
        self.recorder = None

    def __call__(self, t: float, plant, system) -> None:
        if self.recorder is None:
            from wbc.render import VideoRecorder  # optional dependency (imageio)

            self.recorder = VideoRecorder(plant, self.path, fps=30.0)
        self.recorder.capture()

    def close(self):
        return None if self.recorder is None else self.recorder.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="trifinger_cube", description=__doc__.split("\n")[0])
    parser.add_argument("--level", type=int, nargs="+", default=[3], choices=LEVELS)
    parser.add_argument("--object", default="cube", choices=["cube", "cuboid"])
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--grasp", default="qp", choices=[m.value for m in GraspMode])
    parser.add_argument("--seed", type=int, default=0, help="first task index (fixed goals)")
    parser.add_argument(
        "--episode-seconds", type=float, default=10.0, help="simulated length [s] (benchmark: 15)"
    )
    parser.add_argument(
        "--planned-seconds",
        type=float,
        default=15.0,
        help="the episode length the controller is told [s] (default: the benchmark's 15)",
    )
    parser.add_argument("--full-episodes", action="store_true", help="no early stop")
    cam = parser.add_mutually_exclusive_group()
    cam.add_argument("--camera-noise", action="store_true", help="10 Hz, 90 ms, 2 mm, 2 deg")
    cam.add_argument("--ideal-camera", action="store_true", help="true pose every tick (default)")
    parser.add_argument(
        "--l4-strategy",
        default="regrasp",
        choices=list(ROTATION_STRATEGIES),
        help="level 4: regrasp (one or two in-hand turns, put down in between; default), "
        "direct (one grasp, at most 1.8 rad) or decompose (flips / yaw steps with re-grasps)",
    )
    parser.add_argument(
        "--gains",
        type=Path,
        help="JSON of gain values replacing the defaults for the object and level: a flat "
        '{"name": value} or the file `python -m wbc.trifinger.tune --json` writes (its '
        "best_params)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        help="episodes in this many processes (the same results as 1; not with --video)",
    )
    parser.add_argument("--json", type=Path)
    parser.add_argument("--plots", type=Path)
    parser.add_argument("--video", type=Path, help="film the first episode (.mp4)")
    parser.add_argument(
        "--evaluate",
        action="store_true",
        help="the evaluation table: levels 1-4, 20 fixed goals each (--episodes to change)",
    )
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    if not (np.isfinite(args.planned_seconds) and args.planned_seconds > 0):
        parser.error(f"--planned-seconds must be > 0, got {args.planned_seconds}")
    if args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    if args.workers > 1 and args.video is not None:
        parser.error("--video films in the main process: use it with --workers 1")
    if args.evaluate:
        if "--level" not in (argv if argv is not None else sys.argv[1:]):  # all levels
            args.level = list(LEVELS)
        given = argv if argv is not None else sys.argv[1:]
        if "--episodes" not in given:
            args.episodes = 20
        if "--episode-seconds" not in given:
            args.episode_seconds = 15.0  # the benchmark's budget
    ran_on = environment()  # at the start: the commit of the code that runs
    scene = make_scene(args.object)
    half = 0.5 * np.array(scene.params[f"{args.object}_size_m"])
    changes = _read_gains(parser, args.gains)
    try:
        for level in args.level:  # every name checked before any episode runs
            _gains_for(level, half, changes)
    except InvalidInput as exc:
        parser.error(f"--gains {str(args.gains)!r}: {exc}")
    table = {}
    for level in args.level:
        tasks = goal_set(level, args.seed + args.episodes, half_sizes_m=half)[args.seed :]
        config = EpisodeConfig(
            object=args.object,
            mode=GraspMode(args.grasp),
            seconds=args.episode_seconds,
            camera="noisy" if args.camera_noise else "ideal",
            stop_when_held=not args.full_episodes,
            planned_seconds=args.planned_seconds,
            rotation_strategy=args.l4_strategy,
            gains=_gains_for(level, half, changes),
        )
        rows = []
        if args.workers > 1:
            done = run_episodes(tasks, config, args.workers)
        else:
            done = (_filmed(args, level, k, task, config) for k, task in enumerate(tasks))
        for k, (result, wall_s) in enumerate(_progress(done, f"level {level}", len(tasks))):
            row = result.summary()
            row["wall_s"] = wall_s
            rows.append(row)
            if args.plots is not None:
                _plots(args.plots, level, args.seed + k, result, config_mu(config))
        costs = np.array([r["cost"] for r in rows])
        ttg = [r["time_to_goal_s"] for r in rows if r["time_to_goal_s"] is not None]
        table[level] = {
            "mean_cost": float(costs.mean()),
            "median_cost": float(np.median(costs)),
            "success_rate": float(np.mean([r["success"] for r in rows])),
            "time_to_goal_s": float(np.mean(ttg)) if ttg else None,
            "tick_median_us": float(np.median([r["tick_median_us"] for r in rows])),
            "target_cost": TARGET_COST[level],
            "published_cost": PUBLISHED_COST[level],
            "episodes": rows,
        }
    print(
        f"{'level':>5} {'grasp':>13} {'mean cost':>10} {'median':>9} {'success':>8} "
        f"{'t_goal [s]':>10} {'tick [us]':>9} {'target':>7} {'published':>9}"
    )
    for level, r in table.items():
        ttg = "-" if r["time_to_goal_s"] is None else f"{r['time_to_goal_s']:.2f}"
        print(
            f"{level:>5} {args.grasp:>13} {r['mean_cost']:>10.4f} {r['median_cost']:>9.4f} "
            f"{r['success_rate']:>8.0%} {ttg:>10} {r['tick_median_us']:>9.0f} "
            f"{r['target_cost']:>7} {r['published_cost']:>9}"
        )
    for level, r in table.items():
        if level == 4 or len(args.level) == 1:
            print(f"level {level} per goal:  goal    cost  pos [mm]  rot [deg]  success")
            for k, e in enumerate(r["episodes"]):
                print(
                    f"{'':>18}{args.seed + k:>5} {e['cost']:>7.4f} {e['position_error_mm']:>9.1f} "
                    f"{e['rotation_error_deg']:>10.1f}  {e['success']}"
                )
    if args.json is not None:
        out = {
            "object": args.object,
            "grasp": args.grasp,
            "camera": config.camera,
            "gains": changes,
            "environment": ran_on,
            "levels": table,
        }
        args.json.write_text(json.dumps(out, indent=2))
        print(f"json: {args.json}")
    return 0


def _read_gains(parser: argparse.ArgumentParser, path: Path | None) -> dict[str, float]:
    """The gain changes in ``path`` (a flat dict, or a tune result's ``best_params``)."""
    if path is None:
        return {}
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        parser.error(f"--gains {str(path)!r}: {exc}")
    if isinstance(data, dict) and isinstance(data.get("best_params"), dict):
        data = data["best_params"]
    if not isinstance(data, dict) or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in data.values()
    ):
        parser.error(f"--gains {str(path)!r}: expected a JSON object of name: number")
    return {str(k): float(v) for k, v in data.items()}


def _gains_for(level: int, half: np.ndarray, changes: dict[str, float]):
    """The object's and level's default gains with ``changes``, or None (the defaults)."""
    if not changes:
        return None
    return Gains.defaults(level, is_elongated(half)).replace(**changes)


def config_mu(config: EpisodeConfig) -> float:
    return (config.gains or Gains()).friction_mu


if __name__ == "__main__":
    raise SystemExit(main())
