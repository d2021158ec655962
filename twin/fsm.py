"""Guarded finite state machines whose guards are data.

The thesis's controllers (Fig. 4.8 pick, Fig. 4.11 place, Fig. 5.8 dynamic
pick, Fig. 6.9 serpentine grasp) are state machines whose edges are *guard
conditions* on sensed values (eqs. 4.2.1–4.2.6, 5.3.1–5.3.3, 6.2.1–6.2.3).
Here a guard is a conjunction of :class:`Condition` records (signal, comparison,
threshold), so thresholds are configurable and every transition can report
exactly which guard fired and the values it saw.

A machine consumes one dict of named values per sample (the concrete machines
compute those from raw samples such as ``(t, θ_M1, θ_M2, τ_M1, τ_M2)``) and
returns the command of its current state plus the transition taken, if any.
It knows nothing of where samples come from: simulator, emulator or a real arm.
The machine injects ``t_state`` (seconds since the current state was entered)
into the values, so guards can require a minimum dwell.

Speed (the closed-loop twins step a machine every 10 ms of simulated time):
:func:`compile_guard` binds each guard's comparisons once (no per-condition
dispatch on the operator), and a machine indexes its transitions by
source state. Both reproduce :meth:`Guard.holds` and the original scan
exactly, including which error a missing signal raises (the compiled guard
falls back to :meth:`Guard.holds` on a ``KeyError``); tests/test_machine_fast.py
replays recorded outputs of the original code.
"""

from __future__ import annotations

import operator
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Generic, Literal, TypeVar

from twin.errors import TwinInputError

Op = Literal[">", ">=", "<", "<=", "==", "!="]

_OPS: dict[str, Callable[[float, float], bool]] = {
    ">": operator.gt,
    ">=": operator.ge,
    "<": operator.lt,
    "<=": operator.le,
}


class MachineError(TwinInputError):
    """A state machine defined inconsistently, or fed a sample it cannot use."""


@dataclass(frozen=True)
class Condition:
    """``values[signal] <op> threshold``; ``==``/``!=`` compare within ``tol``."""

    signal: str
    op: Op
    threshold: float
    tol: float = 0.0

    def __post_init__(self) -> None:
        if self.op not in (*_OPS, "==", "!="):
            raise MachineError(f"unknown comparison {self.op!r} in condition on {self.signal!r}")

    def holds(self, values: Mapping[str, float]) -> bool:
        """Whether the condition holds for ``values`` (missing signal → error)."""
        try:
            v = float(values[self.signal])
        except KeyError as exc:
            raise MachineError(
                f"guard needs signal {self.signal!r}, sample has {sorted(values)}"
            ) from exc
        if self.op == "==":
            return abs(v - self.threshold) <= self.tol
        if self.op == "!=":
            return abs(v - self.threshold) > self.tol
        return _OPS[self.op](v, self.threshold)

    def describe(self) -> str:
        """Human-readable form, e.g. ``tau_m2 > 0.12``."""
        tol = f" ± {self.tol:g}" if self.op in ("==", "!=") and self.tol else ""
        return f"{self.signal} {self.op} {self.threshold:g}{tol}"


@dataclass(frozen=True)
class Guard:
    """A named conjunction of conditions, with the thesis equation it comes from."""

    name: str
    conditions: tuple[Condition, ...]
    equation: str = ""

    def holds(self, values: Mapping[str, float]) -> bool:
        """All conditions hold."""
        return all(c.holds(values) for c in self.conditions)

    def describe(self) -> str:
        """E.g. ``A0: tau_m2 > 0.12 and theta_m1 == 0 ± 0.01 (eq. 4.2.1)``."""
        body = " and ".join(c.describe() for c in self.conditions) or "always"
        eq = f" (eq. {self.equation})" if self.equation else ""
        return f"{self.name}: {body}{eq}"

    def with_threshold(self, signal: str, threshold: float) -> Guard:
        """A copy with the threshold of every condition on ``signal`` replaced."""
        if not any(c.signal == signal for c in self.conditions):
            raise MachineError(f"guard {self.name} has no condition on {signal!r}")
        conds = tuple(
            Condition(c.signal, c.op, threshold, c.tol) if c.signal == signal else c
            for c in self.conditions
        )
        return Guard(self.name, conds, self.equation)

    def signals(self) -> set[str]:
        """Signals this guard reads."""
        return {c.signal for c in self.conditions}


@dataclass(frozen=True)
class Transition:
    """Edge ``source → target`` taken when ``guard`` holds (first match wins)."""

    source: str
    target: str
    guard: Guard


@dataclass(frozen=True)
class Event:
    """A transition that happened: time, states, the guard that fired, the values seen."""

    t: float
    source: str
    target: str
    guard: str
    values: Mapping[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "t": self.t,
            "source": self.source,
            "target": self.target,
            "guard": self.guard,
            "values": {k: float(v) for k, v in self.values.items()},
        }


Holds = Callable[[Mapping[str, float]], bool]


def _test(op: str, threshold: float, tol: float) -> Callable[[float], bool]:
    """``v ↦ Condition.holds`` for one comparison, as :meth:`Condition.holds` evaluates it."""
    if op == ">":
        return lambda v: v > threshold
    if op == ">=":
        return lambda v: v >= threshold
    if op == "<":
        return lambda v: v < threshold
    if op == "<=":
        return lambda v: v <= threshold
    if op == "==":
        return lambda v: abs(v - threshold) <= tol
    return lambda v: abs(v - threshold) > tol  # "!=" (ops were validated by Condition)


def compile_guard(guard: Guard, *, floats: bool = False) -> Holds:
    """A function equal to ``guard.holds``, with each comparison bound once.

    ``floats=True`` is for values that are all exact ``float`` s (then
    ``float(v)`` is ``v`` and is skipped). Conditions are evaluated in order
    and stop at the first that fails, as :meth:`Guard.holds` does; a missing
    signal (``KeyError``) re-runs :meth:`Guard.holds`, which raises the same
    :class:`MachineError` it always did. Guards or conditions of subclasses
    (which may override ``holds``) are not compiled: their own ``holds`` is
    returned.
    """
    if type(guard) is not Guard or any(type(c) is not Condition for c in guard.conditions):
        return guard.holds
    tests = tuple((c.signal, _test(c.op, c.threshold, c.tol)) for c in guard.conditions)
    reference = guard.holds
    if len(tests) == 1:  # the common case: one comparison, no loop
        ((key, test),) = tests

        def holds_one(v: Mapping[str, float]) -> bool:
            try:
                return test(v[key] if floats else float(v[key]))
            except KeyError:
                return reference(v)

        return holds_one

    def holds(v: Mapping[str, float]) -> bool:
        try:
            for key, test in tests:
                if not test(v[key] if floats else float(v[key])):
                    return False
            return True
        except KeyError:
            return reference(v)

    return holds


C = TypeVar("C")


class StateMachine(Generic[C]):
    """A guarded state machine emitting one command per state.

    ``transitions`` are tried in order for the current state; the first whose
    guard holds is taken (at most one transition per sample). ``commands`` maps
    each state to the command the plant should follow while in it.
    """

    def __init__(
        self,
        *,
        states: Sequence[str],
        initial: str,
        transitions: Sequence[Transition],
        commands: Mapping[str, C],
        terminal: Sequence[str] = (),
    ) -> None:
        known = set(states)
        if initial not in known:
            raise MachineError(f"initial state {initial!r} is not one of {sorted(known)}")
        for tr in transitions:
            if tr.source not in known or tr.target not in known:
                raise MachineError(
                    f"transition {tr.source!r} → {tr.target!r} uses an unknown state"
                )
        missing = known - set(commands)
        if missing:
            raise MachineError(f"no command for states {sorted(missing)}")
        self.states = tuple(states)
        self.initial = initial
        self.transitions = tuple(transitions)
        self.commands = dict(commands)
        self.terminal = frozenset(terminal)
        self.state = initial
        self.events: list[Event] = []
        self._t_enter: float | None = None
        # Compiled guards by source state, in transition order, for ``transitions``
        # as they were when compiled (rebuilt if the attribute is replaced).
        self._compiled_for: Sequence[Transition] | None = None
        self._tables: dict[bool, dict[str, tuple[tuple[Holds, Transition], ...]]] = {}

    def reset(self) -> None:
        """Back to the initial state with no history."""
        self.state = self.initial
        self.events = []
        self._t_enter = None

    @property
    def done(self) -> bool:
        """Whether the machine has reached a terminal state."""
        return self.state in self.terminal

    def step(self, t: float, values: Mapping[str, float]) -> tuple[C, Event | None]:
        """Feed one sample's values at time ``t`` (s); return (command, event or None)."""
        if self._t_enter is None:
            self._t_enter = t
        if self.events and t < self.events[-1].t:
            raise MachineError(
                f"samples must be in time order: got t={t} after t={self.events[-1].t}"
            )
        vals = dict(values)
        vals["t_state"] = t - self._t_enter
        return self._fire(t, vals, False)

    def step_owned(
        self, t: float, values: dict[str, float], t_enter: float | None
    ) -> tuple[C, Event | None]:
        """:meth:`step` for a caller that built ``values`` for this call only.

        ``values`` must hold only exact ``float`` s and ``t_state = t - t_enter``.
        When ``t_enter`` is this machine's own entry time (the same object, so
        ``t_state`` is bit for bit what :meth:`step` would write), ``values`` is
        used without the copy :meth:`step` makes, and is not modified.
        """
        if self._t_enter is None:
            self._t_enter = t
        if self.events and t < self.events[-1].t:
            raise MachineError(
                f"samples must be in time order: got t={t} after t={self.events[-1].t}"
            )
        if t_enter is not self._t_enter or "t_state" not in values:
            values = dict(values)
            values["t_state"] = t - self._t_enter
        return self._fire(t, values, True)

    def _table(self, floats: bool) -> dict[str, tuple[tuple[Holds, Transition], ...]]:
        """The transitions by source state, in order, with their compiled guards."""
        if self._compiled_for is not self.transitions:
            self._compiled_for = self.transitions
            self._tables = {}
        table = self._tables.get(floats)
        if table is None:
            rows: dict[str, list[tuple[Holds, Transition]]] = {}
            for tr in self.transitions:
                rows.setdefault(tr.source, []).append((compile_guard(tr.guard, floats=floats), tr))
            table = self._tables[floats] = {k: tuple(v) for k, v in rows.items()}
        return table

    def _fire(self, t: float, vals: dict[str, float], floats: bool) -> tuple[C, Event | None]:
        """Take the first transition out of the current state whose guard holds."""
        event: Event | None = None
        state = self.state
        if state not in self.terminal:
            for holds, tr in self._table(floats).get(state, ()):
                if holds(vals):
                    event = Event(
                        t=t,
                        source=tr.source,
                        target=tr.target,
                        guard=tr.guard.name,
                        values={k: vals[k] for k in sorted(tr.guard.signals())},
                    )
                    self.state = tr.target
                    self._t_enter = t
                    self.events.append(event)
                    break
        return self.commands[self.state], event

    def describe(self) -> list[str]:
        """One line per transition, for docs and the viewer."""
        return [f"{tr.source} → {tr.target} when {tr.guard.describe()}" for tr in self.transitions]
