"""Bayesian tuning of the TriFinger gains and thresholds with Optuna.

The objective is the mean last-step cost of short episodes on **training** goals
(:func:`~wbc.trifinger.benchmark.goal_set` ``split="train"``); the held-out cost before and
after tuning is measured on the **evaluation** goals (``split="eval"``), which the study never
sees. The sampler is Optuna's Gaussian-process sampler when it can run (it needs PyTorch),
else TPE. The study is stored in SQLite by default (``sqlite:///trifinger_tune.db``); any
Optuna storage URL works (``--storage postgresql://...``), so several processes or machines
can work on one study (same ``--study-name``).

    python -m wbc.trifinger.tune --level 3 --trials 20

Optuna is an optional dependency (``pip install wbc[tune]``), imported only when tuning.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
from dataclasses import asdict, dataclass, field

import numpy as np

from wbc.errors import InvalidInput, WbcError

from .benchmark import LEVELS, goal_set
from .controller import Gains, GraspMode
from .episode import EpisodeConfig, run_episode

__all__ = [
    "MissingDependency",
    "SEARCH_SPACE",
    "TuneResult",
    "evaluate_gains",
    "tune",
    "main",
]

#: tuned gains: name -> (low, high, log scale). Stiffness per axis, wrench (orientation)
#: gains, minimum normal force and squeeze, the contact switching threshold
SEARCH_SPACE: dict[str, tuple[float, float, bool]] = {
    "object_kp_xy": (20.0, 300.0, True),  # [1/s²]
    "object_kp_z": (20.0, 300.0, True),  # [1/s²]
    "object_kd_xy": (4.0, 40.0, True),  # [1/s]
    "object_kd_z": (4.0, 40.0, True),  # [1/s]
    "object_ki_xy": (0.0, 200.0, False),  # [1/s³]
    "object_ki_z": (0.0, 200.0, False),  # [1/s³]
    "rotation_kp": (100.0, 1500.0, True),  # [1/s²]
    "rotation_kd": (10.0, 100.0, True),  # [1/s]
    "min_normal_force_N": (0.1, 1.0, False),
    "squeeze_force_N": (0.5, 3.0, False),
    "touch_threshold_N": (0.05, 0.4, False),
}


class MissingDependency(WbcError, ImportError):
    """An optional dependency is not installed."""


def _optuna():
    try:
        import optuna
    except ImportError as exc:
        raise MissingDependency(
            "tuning needs optuna, which is not installed: pip install 'wbc[tune]'"
        ) from exc
    return optuna


def _sampler(optuna, seed: int):
    """GP sampler if PyTorch is importable (Optuna's GPSampler needs it), else TPE."""
    if importlib.util.find_spec("torch") is not None:
        return optuna.samplers.GPSampler(seed=seed), "gp"
    return optuna.samplers.TPESampler(seed=seed), "tpe"


@dataclass
class TuneResult:
    """What :func:`tune` found.

    Attributes:
        cost_before, cost_after: mean last-step cost on the held-out evaluation goals with
            the default and the tuned gains [-].
        best_params: the tuned values (names of :class:`~wbc.trifinger.controller.Gains`).
        best_train_cost: the study's best training objective [-].
        n_trials: trials in the study (all processes); sampler: ``"gp"`` or ``"tpe"``.
    """

    cost_before: float
    cost_after: float
    best_params: dict[str, float]
    best_train_cost: float
    n_trials: int
    sampler: str
    storage: str
    eval_costs_before: list[float] = field(default_factory=list)
    eval_costs_after: list[float] = field(default_factory=list)


def evaluate_gains(
    gains: Gains,
    tasks,
    *,
    seconds: float,
    mode: GraspMode = GraspMode.QP,
    camera: str = "ideal",
) -> list[float]:
    """Last-step cost [-] of one episode per task with ``gains`` (episodes stop once held)."""
    config = EpisodeConfig(mode=mode, gains=gains, seconds=seconds, camera=camera, record=False)
    return [run_episode(task, config).cost for task in tasks]


def tune(
    level: int = 3,
    *,
    n_trials: int = 10,
    n_train: int = 3,
    n_eval: int = 3,
    seconds: float = 8.0,
    storage: str | None = "sqlite:///trifinger_tune.db",
    study_name: str | None = None,
    seed: int = 0,
    mode: GraspMode = GraspMode.QP,
    camera: str = "ideal",
    params: list[str] | None = None,
) -> TuneResult:
    """Tune the gains of ``level`` on training goals; report the held-out cost.

    Args:
        level: benchmark level (1-4).
        n_trials: trials this call runs (added to those already in the study).
        n_train, n_eval: training goals (objective) and evaluation goals (held out).
        seconds: episode length [s].
        storage: an Optuna storage URL (default SQLite in the working directory), or None
            for an in-memory study.
        study_name: default ``trifinger-L{level}-{mode}``.
        seed: sampler seed.
        mode, camera: as in :class:`~wbc.trifinger.episode.EpisodeConfig`.
        params: the names of :data:`SEARCH_SPACE` to tune (default all).

    Raises:
        InvalidInput: bad level, counts or parameter names. MissingDependency: no optuna.
    """
    if level not in LEVELS:
        raise InvalidInput(f"unknown level {level!r}; valid levels: {list(LEVELS)}")
    for name, n in (("n_trials", n_trials), ("n_train", n_train), ("n_eval", n_eval)):
        if int(n) != n or n < 1:
            raise InvalidInput(f"{name} must be a positive integer, got {n!r}")
    params = list(SEARCH_SPACE) if params is None else list(params)
    bad = sorted(set(params) - set(SEARCH_SPACE))
    if bad:
        raise InvalidInput(f"unknown tuning parameters {bad}; valid: {sorted(SEARCH_SPACE)}")
    optuna = _optuna()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    train = goal_set(level, n_train, split="train")
    held_out = goal_set(level, n_eval, split="eval")
    sampler, sampler_name = _sampler(optuna, seed)
    study = optuna.create_study(
        study_name=study_name or f"trifinger-L{level}-{mode.value}",
        storage=storage,
        sampler=sampler,
        direction="minimize",
        load_if_exists=True,
    )
    defaults = asdict(Gains())
    if not study.trials:
        study.enqueue_trial({name: defaults[name] for name in params})

    def objective(trial) -> float:
        values = {
            name: trial.suggest_float(name, *SEARCH_SPACE[name][:2], log=SEARCH_SPACE[name][2])
            for name in params
        }
        costs = evaluate_gains(
            Gains().replace(**values), train, seconds=seconds, mode=mode, camera=camera
        )
        return float(np.mean(costs))

    study.optimize(objective, n_trials=int(n_trials))
    best = dict(study.best_params)
    before = evaluate_gains(Gains(), held_out, seconds=seconds, mode=mode, camera=camera)
    after = evaluate_gains(
        Gains().replace(**best), held_out, seconds=seconds, mode=mode, camera=camera
    )
    return TuneResult(
        float(np.mean(before)),
        float(np.mean(after)),
        best,
        float(study.best_value),
        len(study.trials),
        sampler_name,
        "memory" if storage is None else storage,
        before,
        after,
    )


def main(argv: list[str] | None = None) -> int:
    """Command line: tune, print held-out cost before / after and the tuned gains (JSON)."""
    parser = argparse.ArgumentParser(prog="python -m wbc.trifinger.tune", description=__doc__)
    parser.add_argument("--level", type=int, default=3, choices=LEVELS)
    parser.add_argument("--trials", type=int, default=10)
    parser.add_argument("--train-goals", type=int, default=3)
    parser.add_argument("--eval-goals", type=int, default=3)
    parser.add_argument("--episode-seconds", type=float, default=8.0)
    parser.add_argument("--storage", default="sqlite:///trifinger_tune.db", help="Optuna URL")
    parser.add_argument("--study-name")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--grasp", default="qp", choices=[m.value for m in GraspMode])
    parser.add_argument("--camera-noise", action="store_true")
    parser.add_argument("--params", nargs="+", choices=sorted(SEARCH_SPACE))
    args = parser.parse_args(argv)
    result = tune(
        args.level,
        n_trials=args.trials,
        n_train=args.train_goals,
        n_eval=args.eval_goals,
        seconds=args.episode_seconds,
        storage=args.storage,
        study_name=args.study_name,
        seed=args.seed,
        mode=GraspMode(args.grasp),
        camera="noisy" if args.camera_noise else "ideal",
        params=args.params,
    )
    print(
        f"level {args.level}: held-out cost {result.cost_before:.5f} (default gains) -> "
        f"{result.cost_after:.5f} (tuned); {result.n_trials} trials, {result.sampler} sampler, "
        f"storage {result.storage}"
    )
    print(json.dumps(result.best_params, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
