"""A missing robot-description package is reported with the command that installs it."""

import importlib.util
import sys

import pytest

from wbc.errors import ModelNotFound
from wbc.models import assets


def test_missing_fingers_package_says_what_to_install(monkeypatch):
    assets.fingers_dir.cache_clear()
    real = importlib.util.find_spec

    def fake(name, *args, **kwargs):
        return None if name == "robot_properties_fingers" else real(name, *args, **kwargs)

    monkeypatch.setattr(importlib.util, "find_spec", fake)
    with pytest.raises(ModelNotFound, match="pip install robot-properties-fingers"):
        assets.fingers_dir()
    assets.fingers_dir.cache_clear()


def test_missing_example_robot_data_says_what_to_install(monkeypatch):
    assets.example_robot_data_dir.cache_clear()
    monkeypatch.setattr(sys, "path", ["/nonexistent"])
    monkeypatch.setattr(assets.site, "getsitepackages", lambda: [])
    with pytest.raises(ModelNotFound, match="pip install example-robot-data"):
        assets.example_robot_data_dir()
    monkeypatch.undo()
    assets.example_robot_data_dir.cache_clear()
    assert assets.example_robot_data_dir().is_dir()  # found again once the path is back
