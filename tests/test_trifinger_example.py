"""The TriFinger example's ``--gains``: a tune result or a flat file replaces the defaults of
the object and level; a bad name or file is refused before any episode runs."""

from __future__ import annotations

import importlib.util
import json
import re

import pytest

from wbc import cli
from wbc.trifinger.controller import Gains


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
