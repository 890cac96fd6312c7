"""Bayesian tuning of the TriFinger gains and thresholds with Optuna.

The objective is the mean last-step cost of short episodes on **training** goals
(:func:`~wbc.trifinger.benchmark.goal_set` ``split="train"``); the held-out cost before and
after tuning is measured on the **evaluation** goals (``split="eval"``), which the study never
sees. The sampler is Optuna's Gaussian-process sampler when it can run (it needs PyTorch),
else TPE. The study is stored in SQLite by default (``sqlite:///trifinger_tune.db``); any
Optuna storage URL works (``--storage postgresql://...``), so several processes or machines
can work on one study (same ``--study-name``).

    python -m wbc.trifinger.tune --level 3 --trials 20
    python -m wbc.trifinger.tune --object cuboid --level 4 --trials 40 --train-goals 16 \
        --eval-first 100 --eval-goals 40 --episode-seconds 15 --json tune.json

Every trial, and the held-out "before", starts from the gains the system uses by default for
that object and level (:meth:`~wbc.trifinger.controller.Gains.defaults`); the first trial of
a new study runs those defaults unchanged.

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
from .episode import EpisodeConfig, make_scene, run_episode
from .grasp import is_elongated

__all__ = [
    "MissingDependency",
    "OBJECTS",
    "SEARCH_SPACE",
    "TuneResult",
    "default_gains",
    "evaluate_gains",
    "task_set",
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
    "object_speed_mps": (0.05, 0.25, False),  # the object reference's mean speed
    "rotation_speed_radps": (0.5, 3.0, False),  # its mean turn rate
}

#: objects of the scene (see :func:`~wbc.trifinger.episode.make_scene`)
OBJECTS = ("cube", "cuboid")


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


def _check_object(object_name: str) -> None:
    if object_name not in OBJECTS:
        raise InvalidInput(f"unknown object {object_name!r}; valid objects: {list(OBJECTS)}")


def _half_sizes(object_name: str) -> np.ndarray:
    """Half sizes (3,) [m] of ``object_name`` in its scene (checked against :data:`OBJECTS`)."""
    _check_object(object_name)
    return 0.5 * np.array(make_scene(object_name).params[f"{object_name}_size_m"])


def default_gains(level: int, object_name: str = "cube") -> Gains:
    """The gains the system uses for ``object_name`` at ``level`` when given none."""
    return Gains.defaults(level, is_elongated(_half_sizes(object_name)))


def task_set(level: int, n: int, *, split: str, first: int = 0, object_name: str = "cube"):
    """Tasks ``first`` .. ``first + n - 1`` of ``split`` for ``object_name`` (its goals
    sampled for its half sizes, as the benchmark example does)."""
    half = _half_sizes(object_name)
    if int(first) != first or first < 0:
        raise InvalidInput(f"first must be an integer >= 0, got {first!r}")
    return goal_set(level, int(first) + n, split=split, half_sizes_m=half)[int(first) :]


def evaluate_gains(
    gains: Gains,
    tasks,
    *,
    seconds: float,
    mode: GraspMode = GraspMode.QP,
    camera: str = "ideal",
    object_name: str = "cube",
) -> list[float]:
    """Last-step cost [-] of one episode per task with ``gains`` (episodes stop once held)."""
    _check_object(object_name)
    config = EpisodeConfig(
        object=object_name, mode=mode, gains=gains, seconds=seconds, camera=camera, record=False
    )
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
    object_name: str = "cube",
    eval_first: int = 0,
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
        object_name: ``"cube"`` or ``"cuboid"``; the study's default name says which.
        eval_first: index of the first held-out evaluation goal (goals already used to
            develop the controller can be skipped).

    Raises:
        InvalidInput: bad level, object, counts or parameter names. MissingDependency: no
            optuna.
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
    base = default_gains(level, object_name)
    run = dict(seconds=seconds, mode=mode, camera=camera, object_name=object_name)
    train = task_set(level, n_train, split="train", object_name=object_name)
    held_out = task_set(level, n_eval, split="eval", first=eval_first, object_name=object_name)
    optuna = _optuna()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler, sampler_name = _sampler(optuna, seed)
    prefix = "trifinger" if object_name == "cube" else f"trifinger-{object_name}"
    study = optuna.create_study(
        study_name=study_name or f"{prefix}-L{level}-{mode.value}",
        storage=storage,
        sampler=sampler,
        direction="minimize",
        load_if_exists=True,
    )
    defaults = asdict(base)
    if not study.trials:
        study.enqueue_trial({name: defaults[name] for name in params})

    def objective(trial) -> float:
        values = {
            name: trial.suggest_float(name, *SEARCH_SPACE[name][:2], log=SEARCH_SPACE[name][2])
            for name in params
        }
        costs = evaluate_gains(base.replace(**values), train, **run)
        return float(np.mean(costs))

    study.optimize(objective, n_trials=int(n_trials))
    best = dict(study.best_params)
    before = evaluate_gains(base, held_out, **run)
    after = evaluate_gains(base.replace(**best), held_out, **run)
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
    parser.add_argument("--object", default="cube", choices=OBJECTS)
    parser.add_argument(
        "--eval-first", type=int, default=0, help="index of the first held-out goal"
    )
    parser.add_argument("--json", help="write the result (and the held-out costs) here")
    args = parser.parse_args(argv)
    if args.eval_first < 0:
        parser.error(f"--eval-first must be >= 0, got {args.eval_first}")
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
        object_name=args.object,
        eval_first=args.eval_first,
    )
    print(
        f"{args.object} level {args.level}: held-out cost {result.cost_before:.5f} (default gains) -> "
        f"{result.cost_after:.5f} (tuned); {result.n_trials} trials, {result.sampler} sampler, "
        f"storage {result.storage}"
    )
    print(json.dumps(result.best_params, indent=2))
    if args.json:
        out = {"command": vars(args), **asdict(result)}
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
        print(f"json: {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
