"""Shared test setup: headless rendering through EGL (mujoco reads MUJOCO_GL at import)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402


def pytest_collection_modifyitems(config, items):
    """Tests marked ``slow`` (long experiments) run only with WBC_SLOW=1."""
    if os.environ.get("WBC_SLOW") == "1":
        return
    skip = pytest.mark.skip(reason="slow experiment: set WBC_SLOW=1 to run it")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
