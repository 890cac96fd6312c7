"""A small finite-state machine for sequencing motion primitives.

Each :meth:`StateMachine.step` does, in order:

1. on the first step, enter the initial state;
2. at most one transition: a pending :meth:`StateMachine.fail`, else the current state's
   timeout (both go to the reset state), else the first of the current state's transitions
   (in insertion order) whose predicate is true;
3. ``update(ctx)`` of the state that is current after step 2.

A transition calls ``exit(ctx)`` of the old state, then ``enter(ctx)`` of the new one, and
appends ``(t, from, to, reason)`` to :attr:`StateMachine.history`. Going to the state one is
already in (a timeout or fail in the reset state) exits and re-enters it.

Example (TriFinger)::

    fsm = StateMachine({"reset": Reset(), "align": Align(timeout_s=3.0), ...}, "reset")
    fsm.add_transition("reset", "align", lambda ctx: ctx.fingers_open)
    ...
    fsm.step(t, ctx)      # each control tick
    fsm.fail("object dropped")
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

import numpy as np

from .errors import InvalidInput

__all__ = ["State", "StateMachine", "Transition"]

Predicate = Callable[[Any], bool]


class State:
    """A state: ``enter``, ``update`` and ``exit`` hooks and an optional timeout.

    Subclass it and override the hooks, or pass callables. The hooks take the user's
    context object (whatever is given to :meth:`StateMachine.step`).

    Args:
        timeout_s: time in the state [s] after which the machine goes to its reset state;
            None for no timeout.
        on_enter, on_update, on_exit: optional callables ``f(ctx)`` run by the default hooks.
    """

    timeout_s: float | None = None

    def __init__(
        self,
        timeout_s: float | None = None,
        *,
        on_enter: Callable[[Any], None] | None = None,
        on_update: Callable[[Any], None] | None = None,
        on_exit: Callable[[Any], None] | None = None,
    ):
        if timeout_s is not None and not (np.isfinite(timeout_s) and timeout_s > 0.0):
            raise InvalidInput(f"timeout_s must be > 0 and finite (or None), got {timeout_s!r}")
        self.timeout_s = None if timeout_s is None else float(timeout_s)
        self._on_enter, self._on_update, self._on_exit = on_enter, on_update, on_exit

    def enter(self, ctx: Any) -> None:
        """Called once when the machine enters the state."""
        if self._on_enter is not None:
            self._on_enter(ctx)

    def update(self, ctx: Any) -> None:
        """Called on every step while the machine is in the state."""
        if self._on_update is not None:
            self._on_update(ctx)

    def exit(self, ctx: Any) -> None:
        """Called once when the machine leaves the state."""
        if self._on_exit is not None:
            self._on_exit(ctx)


class Transition(NamedTuple):
    """One entry of the history: at time ``t`` [s], from ``src`` (None at start) to ``dst``."""

    t: float
    src: str | None
    dst: str
    reason: str


class StateMachine:
    """Named states, guarded transitions, per-state timeouts and a reset state.

    Args:
        states: the states by name.
        initial: name of the state entered on the first :meth:`step`.
        reset_state: where timeouts and :meth:`fail` send the machine; default ``initial``.

    Raises:
        InvalidInput: an unknown state name (the message lists the states), an empty
            ``states``, or a state without ``enter`` / ``update`` / ``exit``.
    """

    def __init__(
        self, states: Mapping[str, State], initial: str, *, reset_state: str | None = None
    ):
        if not states:
            raise InvalidInput("states is empty; a StateMachine needs at least one state")
        for name, state in states.items():
            missing = [
                m for m in ("enter", "update", "exit") if not callable(getattr(state, m, None))
            ]
            if missing:
                raise InvalidInput(f"state {name!r} ({state!r}) has no callable {missing}")
        self._states = dict(states)
        self._check_name(initial, "initial")
        self.reset_state = initial if reset_state is None else reset_state
        self._check_name(self.reset_state, "reset_state")
        self.initial = initial
        self._transitions: dict[str, list[tuple[str, Predicate, str]]] = {n: [] for n in states}
        self._state = initial
        self._started = False
        self._t_enter = 0.0
        self._t_last: float | None = None
        self._pending_failure: str | None = None
        self._history: list[Transition] = []

    def _check_name(self, name: str, what: str) -> None:
        if name not in self._states:
            raise InvalidInput(f"unknown {what} {name!r}; valid states: {sorted(self._states)}")

    # ------------------------------------------------------------------ building
    def add_transition(
        self, src: str, dst: str, predicate: Predicate, *, reason: str | None = None
    ) -> None:
        """Go from ``src`` to ``dst`` when ``predicate(ctx)`` is true.

        Transitions out of one state are tried in the order they were added.

        Args:
            src, dst: state names.
            predicate: ``f(ctx) -> bool``.
            reason: text for the history; default the predicate's name.
        """
        self._check_name(src, "source state")
        self._check_name(dst, "destination state")
        if not callable(predicate):
            raise InvalidInput(f"predicate must be callable f(ctx) -> bool, got {predicate!r}")
        text = reason if reason is not None else getattr(predicate, "__name__", repr(predicate))
        self._transitions[src].append((dst, predicate, text))

    # ------------------------------------------------------------------ running
    @property
    def state(self) -> str:
        """Name of the current state (the initial state before the first step)."""
        return self._state

    @property
    def history(self) -> list[Transition]:
        """All transitions so far, oldest first (a copy)."""
        return list(self._history)

    def time_in_state(self, t: float) -> float:
        """Time [s] since the current state was entered (0 before the first step)."""
        return float(t) - self._t_enter if self._started else 0.0

    def fail(self, reason: str) -> None:
        """Send the machine to the reset state on the next :meth:`step`, recording ``reason``.

        Takes precedence over timeouts and predicates; a second call before the step
        replaces the reason.
        """
        self._pending_failure = str(reason)

    def step(self, t: float, ctx: Any = None) -> str:
        """Advance the machine at time ``t`` [s] (see the module docstring); return the state.

        Raises:
            InvalidInput: ``t`` is not finite or is before the previous step's time.
        """
        t = float(t)
        if not np.isfinite(t):
            raise InvalidInput(f"t must be finite, got {t}")
        if self._t_last is not None and t < self._t_last:
            raise InvalidInput(f"t={t} s is before the previous step's t={self._t_last} s")
        self._t_last = t
        if not self._started:
            self._started = True
            self._enter(t, None, self._state, "start", ctx)
        else:
            self._transition_if_needed(t, ctx)
        self._states[self._state].update(ctx)
        return self._state

    def _transition_if_needed(self, t: float, ctx: Any) -> None:
        if self._pending_failure is not None:
            reason, self._pending_failure = self._pending_failure, None
            self._go(t, self.reset_state, f"fail: {reason}", ctx)
            return
        timeout = self._states[self._state].timeout_s
        elapsed = self.time_in_state(t)
        if timeout is not None and elapsed >= timeout:
            reason = f"timeout: {elapsed:.3f} s in {self._state!r} (timeout_s={timeout})"
            self._go(t, self.reset_state, reason, ctx)
            return
        for dst, predicate, reason in self._transitions[self._state]:
            if predicate(ctx):
                self._go(t, dst, reason, ctx)
                return

    def _go(self, t: float, dst: str, reason: str, ctx: Any) -> None:
        src = self._state
        self._states[src].exit(ctx)
        self._enter(t, src, dst, reason, ctx)

    def _enter(self, t: float, src: str | None, dst: str, reason: str, ctx: Any) -> None:
        self._state, self._t_enter = dst, t
        self._history.append(Transition(t, src, dst, reason))
        self._states[dst].enter(ctx)

    def __repr__(self) -> str:
        return f"StateMachine(state={self._state!r}, states={list(self._states)})"
