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
