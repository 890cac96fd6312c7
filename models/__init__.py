"""Robot and scene builders (installed as ``wbc.models``).

Each builder returns a :class:`~wbc.models.scene.Scene`: the Pinocchio model for the
controller and the MuJoCo model for the plant, built from the same installed description.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from wbc.errors import ModelNotFound

from .scene import Scene

__all__ = ["Scene", "load", "MODEL_NAMES"]

#: model name -> (module, builder function)
_BUILDERS: dict[str, tuple[str, str]] = {
    "trifinger": ("wbc.models.trifinger", "build_trifinger"),
    "panda": ("wbc.models.panda", "build_panda"),
    "humanoid": ("wbc.models.humanoid", "build_humanoid"),
}
MODEL_NAMES = tuple(_BUILDERS)


def load(name: str, **options: Any) -> Scene:
    """Build the scene ``name`` (one of :data:`MODEL_NAMES`) with builder options."""
    if name not in _BUILDERS:
        raise ModelNotFound(f"unknown model {name!r}; valid models: {list(MODEL_NAMES)}")
    module, func = _BUILDERS[name]
    builder: Callable[..., Scene] = getattr(importlib.import_module(module), func)
    return builder(**options)
