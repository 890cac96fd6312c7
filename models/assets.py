"""Where the installed robot descriptions live.

The robot descriptions come from two PyPI packages, found on disk at run time (no network):

* ``robot-properties-fingers``: the TriFinger URDFs and meshes (Python package
  ``robot_properties_fingers``).
* ``example-robot-data``: Panda, Talos, G1, ... installed by cmeel under
  ``<site-packages>/cmeel.prefix/share/example-robot-data/robots``.
"""

from __future__ import annotations

import importlib.util
import site
import sys
from functools import cache
from pathlib import Path

from wbc.errors import ModelNotFound

__all__ = ["fingers_dir", "example_robot_data_dir", "ASSETS_DIR"]

#: files shipped with wbc.models itself
ASSETS_DIR = Path(__file__).resolve().parent / "assets"


@cache
def fingers_dir() -> Path:
    """Folder of the ``robot_properties_fingers`` package (has ``urdf/`` and ``meshes/``)."""
    spec = importlib.util.find_spec("robot_properties_fingers")
    if spec is None or spec.origin is None:
        raise ModelNotFound(
            "the TriFinger description is not installed: pip install robot-properties-fingers"
        )
    return Path(spec.origin).resolve().parent


@cache
def example_robot_data_dir() -> Path:
    """The ``robots/`` folder of ``example-robot-data`` (panda_description, talos_data, ...)."""
    candidates = [Path(p) for p in sys.path if p] + [Path(p) for p in site.getsitepackages()]
    for root in candidates:
        robots = root / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if robots.is_dir():
            return robots
    raise ModelNotFound(
        "example-robot-data is not installed (looked for cmeel.prefix/share/example-robot-data/"
        "robots in site-packages): pip install example-robot-data"
    )
