"""TriFinger gain tuning (Optuna): storage, training / held-out split, errors."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from wbc.errors import InvalidInput
from wbc.trifinger.benchmark import goal_set
from wbc.trifinger.controller import Gains
from wbc.trifinger.tune import SEARCH_SPACE, MissingDependency, evaluate_gains, tune

pytest.importorskip("optuna")


def test_two_tiny_trials_in_a_sqlite_study(tmp_path):
    storage = f"sqlite:///{tmp_path / 'study.db'}"
    kwargs = dict(n_trials=1, n_train=1, n_eval=1, seconds=0.6, storage=storage, level=2)
    kwargs["params"] = ["object_kp_z", "squeeze_force_N"]
    first = tune(**kwargs)
    assert (tmp_path / "study.db").is_file()
    assert first.n_trials == 1 and first.sampler in ("gp", "tpe")
    # the first trial runs the default gains: the held-out "before" cost is theirs
    held_out = goal_set(2, 1, split="eval")
    default_cost = evaluate_gains(Gains(), held_out, seconds=0.6)
    assert first.cost_before == pytest.approx(default_cost[0], abs=1e-9)
    # a second process (here: call) continues the same study from the storage
    second = tune(**kwargs)
    assert second.n_trials == 2
    assert set(second.best_params) == {"object_kp_z", "squeeze_force_N"}
    for name, value in second.best_params.items():
        low, high, _ = SEARCH_SPACE[name]
        assert low <= value <= high
    assert np.isfinite(second.cost_after) and 0.0 <= second.cost_after <= 1.0


def test_tuning_errors(monkeypatch):
    with pytest.raises(InvalidInput, match=r"unknown tuning parameters \['kp'\]; valid:"):
        tune(3, params=["kp"], storage=None)
    with pytest.raises(InvalidInput, match=r"n_trials must be a positive integer, got 0"):
        tune(3, n_trials=0, storage=None)
    with pytest.raises(InvalidInput, match=r"unknown level 7"):
        tune(7, storage=None)
    monkeypatch.setitem(sys.modules, "optuna", None)
    with pytest.raises(MissingDependency, match=r"pip install 'wbc\[tune\]'"):
        tune(3, storage=None)


def test_defaults_are_the_systems_own_for_each_object_and_level():
    from wbc.trifinger.episode import make_scene
    from wbc.trifinger.fsm import TriFingerSystem
    from wbc.trifinger.tune import default_gains

    for object_name, level in (("cube", 3), ("cube", 4), ("cuboid", 2), ("cuboid", 4)):
        scene = make_scene(object_name)
        task = goal_set(level, 1)[0]
        system = TriFingerSystem(scene, task.goal, level)
        assert default_gains(level, object_name) == system.gains, (object_name, level)
    # and they differ where the system's do: the trials start from the right gains
    assert default_gains(4, "cube") != Gains()
    assert default_gains(4, "cuboid").squeeze_force_N == pytest.approx(0.8)
    with pytest.raises(InvalidInput, match=r"level must be 1, 2, 3 or 4, got 0"):
        Gains.defaults(0)


def test_cuboid_study_starts_from_the_cuboid_defaults_on_its_goals(tmp_path):
    from wbc.trifinger.tune import default_gains, task_set

    storage = f"sqlite:///{tmp_path / 'cuboid.db'}"
    result = tune(
        2,
        n_trials=1,
        n_train=1,
        n_eval=1,
        seconds=0.5,
        storage=storage,
        object_name="cuboid",
        eval_first=5,
        params=["squeeze_force_N"],
    )
    held_out = task_set(2, 1, split="eval", first=5, object_name="cuboid")
    expected = evaluate_gains(
        default_gains(2, "cuboid"), held_out, seconds=0.5, object_name="cuboid"
    )
    assert result.cost_before == pytest.approx(expected[0], abs=1e-9)
    # the first trial ran the cuboid defaults unchanged (its squeeze is 0.8 N, not 1.5 N)
    import optuna

    study = optuna.load_study(study_name="trifinger-cuboid-L2-qp", storage=storage)
    assert study.trials[0].params == {"squeeze_force_N": pytest.approx(0.8)}


def test_tuning_rejects_unknown_objects_and_negative_first_goals():
    with pytest.raises(
        InvalidInput, match=r"unknown object 'sphere'; valid objects: \['cube', 'cuboid'\]"
    ):
        tune(3, object_name="sphere", storage=None)
    with pytest.raises(InvalidInput, match=r"first must be an integer >= 0, got -1"):
        tune(3, eval_first=-1, storage=None)
