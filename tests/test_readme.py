"""The README's Python example runs as written and does what it says."""

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_example_runs_and_moves_the_hand(capsys):
    text = README.read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README has no python example"
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)
    out = capsys.readouterr().out
    assert "hand" in out and "last tick: solved" in out
    ctrl, target, state = namespace["ctrl"], namespace["target"], namespace["state"]
    ctrl.state.update(state.q, state.v)
    error = np.linalg.norm(ctrl.state.position("panda_hand_tcp") - target.translation)
    assert error < 1e-3  # no unmodelled friction in this plant: 1.5 s is enough for 11 cm


def test_readme_commands_match_ci():
    text = README.read_text()
    ci = (README.parent / ".ci" / "run").read_text()
    assert 'pip install -e ".[dev]"' in text and 'pip install -e ".[dev]"' in ci
    assert "python -m pytest -q" in text and "python -m pytest -q" in ci
