"""The ``wbc`` command, run in-process through ``wbc.cli.main``."""

from __future__ import annotations

import json

import pytest

import wbc
from wbc import cli
from wbc.models import MODEL_NAMES


@pytest.mark.parametrize("argv", [[], ["bench"], ["demo"], ["models"]])
def test_help_exits_zero_with_usage(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main([*argv, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: " + " ".join(["wbc", *argv]))


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"wbc {wbc.__version__}"


def test_models_lists_the_names(capsys):
    assert cli.main(["models"]) == 0
    assert capsys.readouterr().out.split() == list(MODEL_NAMES)


@pytest.mark.parametrize("argv", [["nope"], []])
def test_unknown_or_missing_command_lists_the_choices(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    if argv:
        assert "invalid choice: 'nope'" in err
        assert all(name in err for name in ("bench", "demo", "models"))
    else:
        assert "required: COMMAND" in err


def test_unknown_demo_names_the_valid_demos(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["demo", "nope"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'nope'" in err
    for name in ("trifinger", "insertion"):
        assert f"'{name}'" in err


def test_demo_paths_are_next_to_the_package():
    root = cli.demo_path("trifinger").parents[1]
    assert (root / "wbc" / "cli.py").is_file()
    assert cli.demo_path("insertion").name == "panda_insertion.py"
    with pytest.raises(wbc.WbcError, match="valid demos: \\['trifinger', 'insertion'"):
        cli.demo_path("nope")


def test_missing_demo_script_says_which_and_why(tmp_path, monkeypatch, capsys):
    missing = tmp_path / "examples" / "trifinger_cube.py"
    monkeypatch.setattr(cli, "demo_path", lambda name: missing)
    assert cli.main(["demo", "trifinger"]) == 1
    err = capsys.readouterr().err
    assert str(missing) in err
    assert "source checkout" in err and "pip install -e ." in err


def test_demo_dispatch_passes_the_remaining_args(tmp_path, monkeypatch, capsys):
    script = tmp_path / "trifinger_cube.py"
    script.write_text(
        "def main(argv=None):\n    print('demo got', argv)\n    return 3 if '--fail' in argv else 0\n"
    )
    monkeypatch.setattr(cli, "demo_path", lambda name: script)
    assert cli.main(["demo", "trifinger", "--steps", "10", "--help"]) == 0
    assert capsys.readouterr().out.strip() == "demo got ['--steps', '10', '--help']"
    assert cli.main(["demo", "trifinger", "--fail"]) == 3


def test_demo_script_without_main_is_an_error(tmp_path, monkeypatch, capsys):
    script = tmp_path / "panda_insertion.py"
    script.write_text("x = 1\n")
    monkeypatch.setattr(cli, "demo_path", lambda name: script)
    assert cli.main(["demo", "insertion"]) == 1
    assert "has no main(argv)" in capsys.readouterr().err


def test_bench_json_and_compare(tmp_path, capsys):
    out = tmp_path / "out.json"
    assert cli.main(["bench", "--quick", "--case", "panda", "--json", str(out)]) == 0
    table = capsys.readouterr().out
    assert table.splitlines()[1].split()[:2] == ["panda", "300"]
    report = json.loads(out.read_text())
    row = report["cases"]["panda"]
    assert list(report["cases"]) == ["panda"]
    assert row["ticks"] == 300 and row["found_rate"] == 1.0
    assert 0 < row["median_us"] <= row["p95_us"] <= row["p99_us"]
    assert report["meta"]["ticks"] == 300

    # b: the same run, twice as slow -> every ratio 2.00
    slow = json.loads(out.read_text())
    for key in ("median_us", "p95_us", "p99_us", "update_us", "assemble_us", "solve_us"):
        slow["cases"]["panda"][key] *= 2
    slow["cases"]["panda"]["result_us"] *= 2
    b = tmp_path / "b.json"
    b.write_text(json.dumps(slow))
    assert cli.main(["bench", "--compare", str(out), str(b)]) == 0
    line = next(s for s in capsys.readouterr().out.splitlines() if s.startswith("panda"))
    assert line.split()[3:] == ["2.00"] * 7


def test_bench_compare_missing_file(tmp_path, capsys):
    a = tmp_path / "a.json"
    assert cli.main(["bench", "--compare", str(a), str(a)]) == 1
    assert f"benchmark file not found: '{a}'" in capsys.readouterr().err


def test_bench_rejects_bad_options(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["bench", "--case", "atlas"])
    assert exc.value.code == 2
    assert "invalid choice: 'atlas'" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["bench", "--ticks", "0"])
    assert "must be an integer >= 1, got 0" in capsys.readouterr().err
