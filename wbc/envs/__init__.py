"""Gymnasium environments (optional extra: ``pip install 'wbc[rl]'``).

Importing :mod:`wbc.envs` itself needs nothing; the environments import gymnasium when
they are first used and raise an ImportError that says how to install it.
"""

from __future__ import annotations

__all__ = ["PandaInsertionEnv"]


def __getattr__(name: str):
    if name == "PandaInsertionEnv":
        from .insertion_env import PandaInsertionEnv

        return PandaInsertionEnv
    raise AttributeError(f"module 'wbc.envs' has no attribute {name!r}")
