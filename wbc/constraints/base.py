"""Constraint base class: rows ``E x = e`` and ``l <= C x <= u`` on the decision vector."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ..formulation import Layout, TickContext

__all__ = ["Constraint"]


class Constraint(ABC):
    """A constraint fills equality and inequality rows in preallocated blocks.

    Subclasses give their row counts for a layout (fixed while the structure is unchanged) and
    fill them each tick. The blocks are zeroed once when allocated, then :meth:`init` writes the
    constant entries and :meth:`fill` must write the same varying entries every tick. The
    blocks are views into the QP arrays:
    ``E (n_eq, nx)``, ``e (n_eq,)``, ``C (n_in, nx)``, ``lower (n_in,)``, ``upper (n_in,)``.
    """

    name = "constraint"

    def n_eq(self, layout: Layout) -> int:
        return 0

    def n_in(self, layout: Layout) -> int:
        return 0

    def init(self, layout: Layout, E, e, C, lower, upper) -> None:
        """Write the entries that never change while the structure is unchanged (called once
        after the blocks are allocated). ``fill`` then writes only what changes per tick."""
        return None

    @abstractmethod
    def fill(
        self,
        ctx: TickContext,
        E: np.ndarray,
        e: np.ndarray,
        C: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
    ) -> None:
        """Write this tick's varying entries into the blocks (see the class docstring)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
