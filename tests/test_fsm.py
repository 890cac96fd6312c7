"""Finite-state machine: sequencing, timeouts, fail(), enter/exit counts, name errors."""

from collections import Counter
from types import SimpleNamespace

import pytest

from wbc.errors import InvalidInput
from wbc.fsm import State, StateMachine, Transition

NAMES = ["reset", "align", "lower", "into", "goal"]


class Recording(State):
    """Counts its enter / update / exit calls in ctx.log."""

    def __init__(self, name, timeout_s=None):
        super().__init__(timeout_s)
        self.name = name

    def enter(self, ctx):
        ctx.log.append(("enter", self.name))

    def update(self, ctx):
        ctx.log.append(("update", self.name))

    def exit(self, ctx):
        ctx.log.append(("exit", self.name))


def _trifinger_like(timeouts=None):
    """Reset → Align → Lower → Into → Goal, each step guarded by ctx.height [m]."""
    timeouts = timeouts or {}
    fsm = StateMachine({n: Recording(n, timeouts.get(n)) for n in NAMES}, "reset")

    def aligned(ctx):
        return ctx.aligned

    fsm.add_transition("reset", "align", lambda ctx: ctx.ready, reason="ready")
    fsm.add_transition("align", "lower", aligned)
    fsm.add_transition("lower", "into", lambda ctx: ctx.height < 0.05, reason="height < 5 cm")
    fsm.add_transition("into", "goal", lambda ctx: ctx.height < 0.01, reason="height < 1 cm")
    return fsm


def _ctx(**kw):
    base = {"ready": False, "aligned": False, "height": 0.2, "log": []}
    base.update(kw)
    return SimpleNamespace(**base)


def test_sequence_follows_predicates():
    fsm = _trifinger_like()
    ctx = _ctx()
    assert fsm.step(0.0, ctx) == "reset"
    assert fsm.step(0.1, ctx) == "reset"
    ctx.ready = True
    assert fsm.step(0.2, ctx) == "align"
    assert fsm.time_in_state(0.5) == pytest.approx(0.3)
    ctx.aligned = True
    assert fsm.step(0.3, ctx) == "lower"
    ctx.height = 0.04  # below 5 cm but not 1 cm: exactly one transition per step
    assert fsm.step(0.4, ctx) == "into"
    assert fsm.step(0.5, ctx) == "into"
    ctx.height = 0.005
    assert fsm.step(0.6, ctx) == "goal"
    assert fsm.history == [
        Transition(0.0, None, "reset", "start"),
        Transition(0.2, "reset", "align", "ready"),
        Transition(0.3, "align", "lower", "aligned"),
        Transition(0.4, "lower", "into", "height < 5 cm"),
        Transition(0.6, "into", "goal", "height < 1 cm"),
    ]


def test_transitions_are_tried_in_insertion_order():
    fsm = StateMachine({"a": State(), "b": State(), "c": State()}, "a")
    fsm.add_transition("a", "c", lambda ctx: True, reason="first")
    fsm.add_transition("a", "b", lambda ctx: True, reason="second")
    fsm.step(0.0)
    assert fsm.step(1.0) == "c"
    assert fsm.history[-1].reason == "first"


def test_timeout_goes_to_reset_state_and_is_recorded():
    fsm = _trifinger_like({"lower": 2.0})
    ctx = _ctx(ready=True, aligned=True)
    for t in (0.0, 0.1, 0.2):
        fsm.step(t, ctx)
    assert fsm.state == "lower"
    ctx.ready = False  # so that reset stays in reset
    fsm.step(2.1, ctx)  # 1.9 s in "lower"
    assert fsm.state == "lower"
    assert fsm.step(2.2, ctx) == "reset"  # 2.0 s in "lower"
    last = fsm.history[-1]
    assert (last.t, last.src, last.dst) == (2.2, "lower", "reset")
    assert last.reason == "timeout: 2.000 s in 'lower' (timeout_s=2.0)"
    assert fsm.time_in_state(2.5) == pytest.approx(0.3)


def test_fail_sends_to_reset_state_from_anywhere():
    fsm = StateMachine(
        {n: Recording(n) for n in NAMES + ["recover"]}, "reset", reset_state="recover"
    )
    fsm.add_transition("reset", "align", lambda ctx: True)
    ctx = _ctx()
    fsm.step(0.0, ctx)
    fsm.step(0.1, ctx)
    assert fsm.state == "align"
    fsm.fail("object dropped")
    assert fsm.state == "align"  # applied on the next step
    assert fsm.step(0.2, ctx) == "recover"
    assert fsm.history[-1] == Transition(0.2, "align", "recover", "fail: object dropped")
    # fail in the reset state re-enters it
    fsm.fail("again")
    fsm.step(0.3, ctx)
    assert fsm.history[-1] == Transition(0.3, "recover", "recover", "fail: again")
    assert ctx.log[-3:] == [("exit", "recover"), ("enter", "recover"), ("update", "recover")]


def test_fail_takes_precedence_over_predicates():
    fsm = _trifinger_like()
    ctx = _ctx(ready=True)
    fsm.step(0.0, ctx)
    fsm.fail("estop")
    assert fsm.step(0.1, ctx) == "reset"
    assert fsm.history[-1].reason == "fail: estop"
    assert fsm.step(0.2, ctx) == "align"


def test_enter_and_exit_called_once_per_visit():
    fsm = _trifinger_like({"align": 1.0})
    ctx = _ctx(ready=True)
    times = [0.0, 0.1, 0.5, 1.1, 1.2, 1.3]  # reset→align, timeout at 1.1, align again at 1.2
    for t in times:
        fsm.step(t, ctx)
    counts = Counter(ctx.log)
    assert counts[("enter", "reset")] == 2
    assert counts[("exit", "reset")] == 2
    assert counts[("enter", "align")] == 2
    assert counts[("exit", "align")] == 1  # still in align
    assert counts[("update", "reset")] == 2  # steps at 0.0 and 1.1
    assert counts[("update", "align")] == 4  # steps at 0.1, 0.5, 1.2, 1.3
    # every exit comes right before the next enter
    visits = [e for e in ctx.log if e[0] != "update"]
    assert visits[:4] == [
        ("enter", "reset"),
        ("exit", "reset"),
        ("enter", "align"),
        ("exit", "align"),
    ]


def test_callable_hooks():
    calls = []
    state = State(on_enter=lambda c: calls.append("in"), on_update=lambda c: calls.append("up"))
    fsm = StateMachine({"only": state}, "only")
    fsm.step(0.0)
    fsm.step(0.1)
    assert calls == ["in", "up", "up"]


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: StateMachine({"a": State(), "b": State()}, "c"), "unknown initial 'c'"),
        (
            lambda: StateMachine({"a": State()}, "a", reset_state="x"),
            "unknown reset_state 'x'",
        ),
        (
            lambda: StateMachine({"a": State(), "b": State()}, "a").add_transition(
                "a", "z", lambda c: True
            ),
            "unknown destination state 'z'",
        ),
        (
            lambda: StateMachine({"a": State(), "b": State()}, "a").add_transition(
                "q", "b", lambda c: True
            ),
            "unknown source state 'q'",
        ),
    ],
)
def test_unknown_names_raise_with_the_list(build, message):
    with pytest.raises(InvalidInput, match=message) as info:
        build()
    assert "valid states: ['a'" in str(info.value)


def test_other_bad_input():
    with pytest.raises(InvalidInput, match=r"timeout_s must be > 0 and finite \(or None\), got -1"):
        State(timeout_s=-1)
    with pytest.raises(InvalidInput, match="states is empty"):
        StateMachine({}, "a")
    with pytest.raises(InvalidInput, match="predicate must be callable"):
        StateMachine({"a": State()}, "a").add_transition("a", "a", True)
    with pytest.raises(InvalidInput, match=r"state 'a' .* has no callable \['update'\]"):
        StateMachine({"a": SimpleNamespace(enter=print, exit=print)}, "a")
    fsm = StateMachine({"a": State()}, "a")
    fsm.step(1.0)
    with pytest.raises(InvalidInput, match=r"t=0.5 s is before the previous step's t=1.0 s"):
        fsm.step(0.5)
