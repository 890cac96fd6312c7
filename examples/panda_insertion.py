"""Panda peg-in-hole experiments: accuracy of PD / PID, insertion per policy and start scenario.

Headless. Prints result tables; ``--json FILE`` writes every table; ``--plot DIR`` saves PNGs
(matplotlib). Examples::

    python examples/panda_insertion.py --experiment accuracy --episodes 10
    python examples/panda_insertion.py --clearance 1 --policy hybrid --scenario below --episodes 5
    python examples/panda_insertion.py --experiment plot --plot out/
    python examples/panda_insertion.py --policy hybrid --policy pid --episodes 100 --json t.json
    MUJOCO_GL=egl python examples/panda_insertion.py --policy hybrid --clearance 0.5 \
        --scenario below --episodes 1 --video out.mp4

``--video FILE`` films the first episode of the first selected cell (``wbc.render``; MP4 with
imageio-ffmpeg, else PNG frames).

The plant has joint friction and damping unknown to the controller and a wrist force reading
with 1 N (σ) Gaussian noise; see :mod:`wbc.insertion.system`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin

from wbc.insertion import (
    CLEARANCES_MM,
    POLICIES,
    SCENARIOS,
    Command,
    HoleGeometry,
    InsertionSystem,
    make_policy,
    run_episode,
    sample_start,
)
from wbc.insertion.policies import PID_INTEGRAL_GAIN, ROTATION_STIFFNESS
from wbc.models.panda import HAND_DOWN_ROTATION

ACCURACY_CENTRE_M = np.array([0.5, 0.0, 0.25])  # centre of the 10 cm target box
ACCURACY_HOLD_S = 3.0
PUBLISHED_ACCURACY = {
    ("pd", 200): "22 ± 9",
    ("pd", 1000): "4.9 ± 2.0",
    ("pid", 200): "20 ± 8",
    ("pid", 1000): "3.9 ± 1.9",
}


def _progress(total: int, label: str):
    """tqdm if installed, else a one-line counter on stderr."""
    try:
        from tqdm import tqdm

        return tqdm(total=total, desc=label, file=sys.stderr)
    except ImportError:
        return _SimpleBar(total, label)


class _SimpleBar:
    def __init__(self, total: int, label: str):
        self.total, self.label, self.n = total, label, 0

    def update(self, n: int = 1) -> None:
        self.n += n
        done = int(30 * self.n / max(self.total, 1))
        print(
            f"\r{self.label} [{'#' * done}{'.' * (30 - done)}] {self.n}/{self.total}",
            end="",
            file=sys.stderr,
            flush=True,
        )

    def close(self) -> None:
        print(file=sys.stderr)


def _mean_std(values) -> str:
    values = np.asarray(values, float)
    return "-" if values.size == 0 else f"{values.mean():.2f} ± {values.std():.2f}"


# ---------------------------------------------------------------------- accuracy
def accuracy(episodes: int, seed: int, friction_compensation: bool = False) -> list[dict]:
    """Random targets in a 10 cm box, held 3 s: translation [mm] and rotation [deg] errors.

    ``friction_compensation``: with the observer's joint-friction feed-forward (off by
    default: the published table is about PD / PID against the friction)."""
    system = InsertionSystem(1.0)
    rng = np.random.default_rng(seed)
    targets = ACCURACY_CENTRE_M + rng.uniform(-0.05, 0.05, (episodes, 3))
    rows = []
    bar = _progress(4 * episodes, "accuracy")
    for name, integral in (("pd", False), ("pid", True)):
        for kp in (200, 1000):
            stiffness = np.r_[np.full(3, float(kp)), np.full(3, ROTATION_STIFFNESS)]
            ki = PID_INTEGRAL_GAIN if integral else np.zeros(6)
            trans, rot = [], []
            for target in targets:
                system.reset()
                target_pose = pin.SE3(HAND_DOWN_ROTATION, target)
                command = Command(target_pose, stiffness, ki)
                command.friction_compensation = friction_compensation
                system.apply_command(command)
                for _ in range(int(round(ACCURACY_HOLD_S / system.policy_period_s))):
                    system.step()
                pose = system.true_tip_pose()
                trans.append(1000.0 * np.linalg.norm(pose.translation - target))
                angle = np.linalg.norm(pin.log3(HAND_DOWN_ROTATION @ pose.rotation.T))
                rot.append(np.degrees(angle))
                bar.update()
            rows.append(
                {
                    "controller": name,
                    "kp_n_per_m": kp,
                    "translation_error_mm": trans,
                    "rotation_error_deg": rot,
                }
            )
    bar.close()
    comp = ", friction compensation on" if friction_compensation else ""
    print(f"\nAccuracy: {episodes} random targets in a 10 cm box, held {ACCURACY_HOLD_S} s{comp}")
    print(
        f"{'controller':<10} {'K_P [N/m]':>9} {'transl. [mm]':>16} {'rot. [deg]':>14} "
        f"{'published [mm]':>15}"
    )
    for r in rows:
        print(
            f"{r['controller']:<10} {r['kp_n_per_m']:>9} {_mean_std(r['translation_error_mm']):>16}"
            f" {_mean_std(r['rotation_error_deg']):>14}"
            f" {PUBLISHED_ACCURACY[(r['controller'], r['kp_n_per_m'])]:>15}"
        )
    return rows


# ---------------------------------------------------------------------- insertion
#: per process: the InsertionSystem of each clearance (built once, reused by its cells)
_SYSTEMS: dict[tuple[float, int], InsertionSystem] = {}


def _cell(
    clearance: float,
    policy_name: str,
    scenario: str,
    episodes: int,
    seed: int,
    time_limit_s: float,
    video: Path | None = None,
    progress=None,
) -> dict:
    """One (clearance, policy, scenario) cell: ``episodes`` episodes from its own seeded
    starts and force noise, so the cell gives the same numbers alone, in a full table, or in
    a worker process."""
    key = (clearance, seed)
    if key not in _SYSTEMS:
        _SYSTEMS[key] = InsertionSystem(clearance, seed=seed)
    system = _SYSTEMS[key]
    geometry = HoleGeometry.of(system)
    cell_seed = [seed, int(clearance * 10), SCENARIOS.index(scenario)]
    rng = np.random.default_rng(cell_seed)
    system.seed_noise(cell_seed + [POLICIES.index(policy_name)])
    results = []
    for k in range(episodes):
        start = sample_start(scenario, geometry, rng)
        policy = make_policy(policy_name, geometry)
        recorder = None
        if video is not None and k == 0:
            from wbc.render import VideoRecorder

            recorder = VideoRecorder(system.plant, video, fps=30.0)
        on_tick = recorder.capture if recorder is not None else None
        results.append(
            run_episode(system, policy, start, time_limit_s=time_limit_s, on_tick=on_tick)
        )
        if recorder is not None:
            print(f"\nwrote {recorder.close()}", file=sys.stderr)
        if progress is not None:
            progress.update()
    ok = [r for r in results if r.success]
    return {
        "clearance_mm": clearance,
        "policy": policy_name,
        "scenario": scenario,
        "episodes": episodes,
        "success_rate": len(ok) / max(episodes, 1),
        "completion_times_s": [r.time_s for r in ok],
        "peak_force_n": [r.peak_force_n for r in results],
        "peak_force_10ms_n": [r.peak_force_10ms_n for r in results],
        "final_depth_mm": [r.final_depth_mm for r in results],
        "final_lateral_mm": [r.final_lateral_mm for r in results],
    }


def _cell_star(args: tuple) -> dict:
    return _cell(*args)


def insertion(
    clearances,
    policies,
    scenarios,
    episodes: int,
    seed: int,
    time_limit_s: float,
    video: Path | None = None,
    workers: int = 1,
) -> list[dict]:
    """Every (clearance, policy, scenario) cell: success rate, times, peak forces.

    Each cell's starts and force noise come from its own seeded generators, so a cell run
    alone (``--policy --clearance --scenario``) gives the same episodes as in the full table,
    and ``workers`` > 1 (cells in parallel processes) gives the same table as 1.
    """
    cells = [
        (clearance, policy_name, scenario, episodes, seed, time_limit_s)
        for clearance in clearances
        for policy_name in policies
        for scenario in scenarios
    ]
    bar = _progress(len(cells) * episodes, "insertion")
    if workers > 1:
        import multiprocessing

        with multiprocessing.get_context("spawn").Pool(min(workers, len(cells))) as pool:
            rows = []
            for row in pool.imap(_cell_star, cells):
                rows.append(row)
                bar.update(episodes)
    else:
        rows = [
            _cell(*cell, video=video if i == 0 else None, progress=bar)
            for i, cell in enumerate(cells)
        ]
    bar.close()
    print(
        f"\nInsertion ({episodes} episodes per cell, time limit {time_limit_s} s; peak contact"
        " force: largest over the cell's episodes, raw 1 kHz and 10 ms-averaged)"
    )
    print(
        f"{'clear.':>6} {'policy':<7} {'scenario':<19} {'success':>7} {'time [s]':>13} "
        f"{'median':>6} {'F 1kHz [N]':>10} {'F 10ms [N]':>11}"
    )
    for r in rows:
        times = r["completion_times_s"]
        median = f"{np.median(times):.2f}" if times else "-"
        print(
            f"{r['clearance_mm']:>6} {r['policy']:<7} {r['scenario']:<19} "
            f"{100 * r['success_rate']:>6.0f}% {_mean_std(times):>13} {median:>6} "
            f"{max(r['peak_force_n']):>10.1f} {max(r['peak_force_10ms_n']):>11.1f}"
        )
    return rows


# ---------------------------------------------------------------------- plots
def sawtooth(out_dir: Path | None, seed: int, time_limit_s: float) -> dict:
    """z force and z stiffness over one 1 mm insertion, variable stiffness and hybrid."""
    system = InsertionSystem(1.0, seed=seed)
    geometry = HoleGeometry.of(system)
    traces = {}
    for name in ("vs_pd", "hybrid"):
        start = sample_start("straight", geometry, np.random.default_rng(seed))
        result = run_episode(
            system,
            make_policy(name, geometry),
            start,
            time_limit_s=time_limit_s,
            trace_ticks=True,
        )
        traces[name] = {"success": result.success, "time_s": result.time_s} | {
            k: result.trace[k] for k in ("tick_t", "tick_force_z", "tick_stiffness_z")
        }
        print(f"{name}: success {result.success}, time {result.time_s:.2f} s")
    if out_dir is not None:
        try:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
        except ImportError:
            print("matplotlib is not installed: no plot (pip install wbc[plots])")
            return traces
        out_dir.mkdir(parents=True, exist_ok=True)
        fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex="col")
        for col, (name, tr) in enumerate(traces.items()):
            axes[0, col].plot(tr["tick_t"], tr["tick_force_z"], lw=0.6)
            axes[0, col].set_title(f"{name} (1 mm clearance)")
            axes[0, col].set_ylabel("measured z force on the hole [N]")
            axes[1, col].plot(tr["tick_t"], tr["tick_stiffness_z"], lw=1.0)
            axes[1, col].set_ylabel("z stiffness [N/m]")
            axes[1, col].set_xlabel("time [s]")
        fig.tight_layout()
        path = out_dir / "insertion_force_stiffness.png"
        fig.savefig(path, dpi=120)
        print(f"saved {path}")
    return traces


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--experiment", choices=("insertion", "accuracy", "plot", "all"), default="insertion"
    )
    parser.add_argument(
        "--clearance",
        type=float,
        choices=CLEARANCES_MM,
        action="append",
        help="clearance [mm] (repeatable; default: all)",
    )
    parser.add_argument(
        "--policy", choices=POLICIES, action="append", help="policy (repeatable; default: all)"
    )
    parser.add_argument(
        "--scenario",
        choices=SCENARIOS,
        action="append",
        help="start scenario (repeatable; default: all)",
    )
    parser.add_argument("--episodes", type=int, default=1, help="episodes per cell")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--time-limit", type=float, default=6.0, help="episode limit [s]")
    parser.add_argument("--json", type=Path, help="write every table to this JSON file")
    parser.add_argument("--plot", type=Path, help="directory for the PNG plots")
    parser.add_argument(
        "--video", type=Path, help="film the first insertion episode to this .mp4 file"
    )
    parser.add_argument(
        "--friction-compensation",
        action="store_true",
        help="accuracy experiment with the observer's friction feed-forward (default: off)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        help="insertion cells run in this many processes (same table as 1; no --video)",
    )
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    if args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    if args.workers > 1 and args.video:
        parser.error("--video films in the main process: use it with --workers 1")
    tables: dict = {"seed": args.seed, "episodes": args.episodes}
    if args.experiment in ("accuracy", "all"):
        tables["accuracy"] = accuracy(args.episodes, args.seed, args.friction_compensation)
    if args.experiment in ("insertion", "all"):
        tables["insertion"] = insertion(
            args.clearance or list(CLEARANCES_MM),
            args.policy or list(POLICIES),
            args.scenario or list(SCENARIOS),
            args.episodes,
            args.seed,
            args.time_limit,
            args.video,
            args.workers,
        )
    if args.experiment in ("plot", "all") or (args.plot and args.experiment != "accuracy"):
        traces = sawtooth(args.plot, args.seed, args.time_limit)
        tables["plot"] = {
            k: {"success": v["success"], "time_s": v["time_s"]} for k, v in traces.items()
        }
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(tables, indent=1))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
