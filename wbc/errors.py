"""Exceptions raised by wbc.

Every error the library raises on bad input is a :class:`WbcError`. The message names the
bad value and, where there is a finite set of valid choices, lists them.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = [
    "WbcError",
    "InvalidFrame",
    "InvalidJoint",
    "InvalidInput",
    "InvalidShape",
    "ModelNotFound",
    "SolverNotFound",
    "StructureError",
]


def _choices(valid: Iterable[str], limit: int = 40) -> str:
    names = sorted(valid)
    shown = ", ".join(repr(n) for n in names[:limit])
    more = f" (and {len(names) - limit} more)" if len(names) > limit else ""
    return f"[{shown}]{more}"


class WbcError(Exception):
    """Base class of every error raised by wbc."""


class InvalidInput(WbcError, ValueError):
    """A value is out of its valid range or of the wrong kind."""


class InvalidShape(InvalidInput):
    """An array has the wrong shape."""

    def __init__(self, what: str, shape: tuple[int, ...], expected: tuple[int, ...] | str):
        super().__init__(f"{what} has shape {shape}, expected {expected}")


class InvalidFrame(WbcError, KeyError):
    """A frame name that the model does not have."""

    def __init__(self, name: str, valid: Iterable[str]):
        self.name = name
        super().__init__(f"unknown frame {name!r}; valid frames: {_choices(valid)}")

    def __str__(self) -> str:  # KeyError quotes its message otherwise
        return str(self.args[0])


class InvalidJoint(WbcError, KeyError):
    """A joint name that the model does not have (or that is not allowed here)."""

    def __init__(self, name: str, valid: Iterable[str]):
        self.name = name
        super().__init__(f"unknown joint {name!r}; valid joints: {_choices(valid)}")

    def __str__(self) -> str:
        return str(self.args[0])


class ModelNotFound(WbcError):
    """A robot description or a model name that cannot be found."""


class SolverNotFound(WbcError):
    """A QP solver name that is not installed."""


class StructureError(WbcError):
    """The problem structure is inconsistent (e.g. a task refers to a missing contact)."""
