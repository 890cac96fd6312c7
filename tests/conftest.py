"""Shared test setup: headless rendering through EGL (mujoco reads MUJOCO_GL at import)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
