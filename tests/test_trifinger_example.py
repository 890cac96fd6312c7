"""The TriFinger example's ``--gains``: a tune result or a flat file replaces the defaults of
the object and level; a bad name or file is refused before any episode runs. ``--workers``
runs the episodes in processes and gives the same episodes as one process."""

from __future__ import annotations

import importlib.util
import json
import re

import pytest

from wbc import cli
from wbc.errors import InvalidInput
from wbc.trifinger.controller import Gains
from wbc.trifinger.episode import run_episodes


@pytest.fixture
def example(monkeypatch):
    spec = importlib.util.spec_from_file_location("trifinger_cube", cli.demo_path("trifinger"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    configs = []
    real = module.run_episode

    def recording(task, config, **kwargs):
        configs.append(config)
        return real(task, config, **kwargs)

    monkeypatch.setattr(module, "run_episode", recording)
    module.configs = configs
    return module


SHORT = ["--level", "1", "--episodes", "1", "--episode-seconds", "0.05"]


def test_a_tune_result_replaces_the_objects_defaults(example, tmp_path, capsys):
    gains = tmp_path / "tuned.json"
    gains.write_text(json.dumps({"cost_before": 0.2, "best_params": {"squeeze_force_N": 0.6}}))
    out = tmp_path / "table.json"
    argv = [*SHORT, "--object", "cuboid", "--gains", str(gains), "--json", str(out)]
    assert example.main(argv) == 0
    (config,) = example.configs
    assert config.gains == Gains.cuboid(1).replace(squeeze_force_N=0.6)
    assert json.loads(out.read_text())["gains"] == {"squeeze_force_N": 0.6}
    # without --gains the system's own defaults (None: chosen for the object and level)
    assert example.main(SHORT) == 0
    assert example.configs[1].gains is None


@pytest.mark.parametrize(
    "content, message",
    [
        ('{"kp": 3.0}', r"unknown gains \['kp'\]; valid names: \["),
        ('{"squeeze_force_N": "high"}', "expected a JSON object of name: number"),
        ("[1, 2]", "expected a JSON object of name: number"),
        ("{not json", "Expecting property name"),
    ],
)
def test_bad_gains_files_are_refused_before_any_episode(
    example, tmp_path, capsys, content, message
):
    gains = tmp_path / "gains.json"
    gains.write_text(content)
    with pytest.raises(SystemExit) as exc:
        example.main([*SHORT, "--gains", str(gains)])
    assert exc.value.code == 2
    assert re.search(message, capsys.readouterr().err)
    assert example.configs == []


def _episodes(path):
    """The per-episode numbers of a table, less the timings (which vary run to run)."""
    timing = {"tick_median_us", "wall_s"}
    levels = json.loads(path.read_text())["levels"]
    return [{k: v for k, v in e.items() if k not in timing} for e in levels["1"]["episodes"]]


def test_workers_give_the_same_episodes_as_one_process(example, tmp_path):
    argv = ["--level", "1", "--episodes", "2", "--episode-seconds", "0.6", "--seed", "3"]
    assert example.main([*argv, "--json", str(tmp_path / "one.json")]) == 0
    assert example.main([*argv, "--workers", "2", "--json", str(tmp_path / "two.json")]) == 0
    one, two = _episodes(tmp_path / "one.json"), _episodes(tmp_path / "two.json")
    assert len(one) == 2 and two == one
    assert one[0]["cost"] != one[1]["cost"]  # two different tasks, not one row copied


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--workers", "0"], "--workers must be >= 1, got 0"),
        (["--workers", "2", "--video", "v.mp4"], "--video films in the main process"),
    ],
)
def test_bad_workers_are_refused_before_any_episode(example, capsys, argv, message):
    with pytest.raises(SystemExit) as exc:
        example.main([*SHORT, *argv])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err
    assert example.configs == []


@pytest.mark.parametrize("workers", [0, -1, 1.5, True, "2"])
def test_run_episodes_refuses_bad_workers(workers):
    with pytest.raises(InvalidInput, match=r"workers must be an integer >= 1, got "):
        next(run_episodes([], workers=workers))
