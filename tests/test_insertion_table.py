"""The insertion experiment script: a cell gives the same numbers alone, in a table, and with
the cells in worker processes (each cell seeds its own starts and force noise)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "examples" / "panda_insertion.py"
CELLS = ["--clearance", "5", "--policy", "hybrid", "--policy", "pd", "--scenario", "straight"]
SHORT = ["--episodes", "1", "--time-limit", "0.3", "--seed", "3"]


def _table(tmp_path: Path, name: str, *argv: str) -> list[dict]:
    out = tmp_path / f"{name}.json"
    subprocess.run(
        [sys.executable, str(SCRIPT), *argv, *SHORT, "--json", str(out)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    return json.loads(out.read_text())["insertion"]


def test_workers_and_single_cells_give_the_same_table(tmp_path):
    one = _table(tmp_path, "one", *CELLS)
    two = _table(tmp_path, "two", *CELLS, "--workers", "2")
    alone = _table(
        tmp_path, "alone", "--clearance", "5", "--policy", "pd", "--scenario", "straight"
    )
    assert [(r["policy"], r["scenario"]) for r in one] == [
        ("hybrid", "straight"),
        ("pd", "straight"),
    ]
    assert two == one
    assert alone == [one[1]]
    # the two policies' episodes differ (the table is not one row copied)
    assert one[0]["peak_force_n"] != one[1]["peak_force_n"]


def test_workers_must_be_positive(tmp_path):
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--workers", "0"], capture_output=True, text=True
    )
    assert done.returncode == 2
    assert "--workers must be >= 1, got 0" in done.stderr
