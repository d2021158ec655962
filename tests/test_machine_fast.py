"""The fast machine step reproduces, bit for bit, the outputs recorded before it existed.

``tests/data/machine_replay.json`` was written by this file's :func:`build`
(``python tests/test_machine_fast.py --write``) with the original, unoptimised
``twin.fsm`` / ``twin.arm_machine``, before they were sped up; the tests rebuild
every record with the current code and compare exactly. A record covers:

* closed-loop sample streams (a toy plant integrates each command; the torques
  are seeded random levels on a 10 mN·m grid around the guards' thresholds)
  through pick and place machines of many configurations, fed as
  :class:`ArmSample` s, tuples, lists and numpy rows: per step the state, the
  command, the event (``repr``, so values' key order and types count) and
  ``last_values`` (keys in order, values and their types), hashed in chunks of
  50 steps, plus every event in full;
* bad input (non-finite, non-numeric, wrong-length, out-of-order samples,
  guards naming missing signals, stepping on after such errors): the error
  type and message, or the outcome;
* the generic :class:`twin.fsm.StateMachine` fed dicts with ints, numpy
  scalars, strings and missing signals;
* the public description of each machine (``describe()``, ``transitions``,
  ``commands``, ``states``).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import random
import sys
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.arm import ArmGeometry
from twin.fsm import Condition, Event, Guard, MachineError, StateMachine, Transition
from twin.pick_fsm import (
    ARM_AFTER_PEAK,
    ArmActions,
    ArmMachine,
    ArmSample,
    FinalRegrasp,
    PickConfig,
    PickMachine,
    PlaceConfig,
    PlaceMachine,
    RegraspBack,
)

FIXTURE = Path(__file__).parent / "data" / "machine_replay.json"
DT = 0.01
STEPS = 600
CHUNK = 50
Machine = PickMachine | PlaceMachine

_C = Condition
CONFIGS: dict[str, Callable[[], Machine]] = {
    "pick": lambda: PickMachine(),
    "pick-no-load-0.1-retry-1": lambda: PickMachine(
        PickConfig(tau_no_load_nm=0.1, default_dwell_s=0.0, max_retries=1)
    ),
    "pick-final-ccw": lambda: PickMachine(PickConfig(final_regrasp=FinalRegrasp())),
    "pick-final-cw-peak": lambda: PickMachine(
        PickConfig(
            final_regrasp=FinalRegrasp(direction="cw"),
            arming={"tip_1": ARM_AFTER_PEAK, "lift": ARM_AFTER_PEAK},
        )
    ),
    "pick-no-arming-dwells": lambda: PickMachine(
        PickConfig(arming={}, dwell_s={"lift": 0.0, "tip_2": 0.2}, max_retries=0)
    ),
    "pick-all-ops": lambda: PickMachine(
        PickConfig(
            a0=Guard(
                "A0", (_C("tau_m2", ">=", 0.12), _C("t_state", "<=", 2.0), _C("t", "!=", 0.3))
            ),
            b0=Guard("B0", (_C("tau_sum", "<", 0.1), _C("dtheta_m2", "==", 0.1, 0.05))),
            c0=Guard("C0", (_C("tau_m1", "<=", 0.2), _C("tau_m2", ">", 0)), "x"),
            actions=ArmActions.for_arm(ArmGeometry()),
        )
    ),
    "place": lambda: PlaceMachine(),
    "place-mean-5": lambda: PlaceMachine(
        PlaceConfig(
            mean_window=5,
            b0_landed=Guard("E0", (_C("tau_excess_mean", "<", 0.1), _C("tau_m1_mean", ">", 0.0))),
        )
    ),
    "place-mean-1-no-load": lambda: PlaceMachine(
        PlaceConfig(mean_window=1, tau_no_load_nm=0.1, default_dwell_s=0.0)
    ),
    "place-back": lambda: PlaceMachine(PlaceConfig(regrasp_back=RegraspBack())),
    "place-back-unarmed": lambda: PlaceMachine(
        PlaceConfig(
            regrasp_back=RegraspBack(direction="ccw", arming=None, tip_arming=None), arming={}
        )
    ),
    # An arming guard that raises on the first sample only (it reads a signal the
    # machine lacks while t < 5 ms); stepping on afterwards is recorded too.
    "pick-arming-raises-once": lambda: PickMachine(
        PickConfig(arming={"regrasp_ccw": Guard("R", (_C("t", "<", 0.005), _C("nope", ">", 0.0)))})
    ),
    # A guard reading a missing signal, reached only once its first condition holds.
    "place-guard-raises-late": lambda: PlaceMachine(
        PlaceConfig(b0=Guard("B0", (_C("tau_excess", "<", 0.04), _C("missing", ">", 0.0))))
    ),
}


def _canon(obj: Any) -> str:
    return json.dumps(obj, separators=(",", ":"), allow_nan=True)


def _digest(records: list[Any]) -> str:
    return hashlib.sha256(_canon(records).encode()).hexdigest()[:16]


def _rates(command: Any) -> tuple[float, float]:
    return float(command.m1.value), float(command.m2.value)


def _feed(rng: random.Random, row: tuple[float, ...]) -> Any:
    form = rng.randrange(8)
    if form == 5:
        return tuple(row)
    if form == 6:
        return list(row)
    if form == 7:
        return np.array(row)
    return ArmSample(*row)


#: The default guards' torque thresholds (N·m): levels hit them exactly now and then.
THRESHOLDS = (0.0, 0.04, 0.06, 0.08, 0.085, 0.12, 0.35, 0.57)


def _level(rng: random.Random, dyadic: bool) -> float:
    if dyadic:  # sums of a few k/1024 are exact, whichever way sum() adds them
        return rng.randint(-5, 90) / 128
    if rng.random() < 0.3:
        return rng.choice(THRESHOLDS)
    return rng.randint(-5, 70) / 100


def _noise(rng: random.Random, dyadic: bool) -> float:
    if rng.random() < 0.5:
        return 0.0
    return rng.randint(-3, 3) / (1024 if dyadic else 500)


def replay(name: str, seed: int) -> dict[str, Any]:
    """Run the closed-loop stream ``seed`` through a fresh machine ``name``."""
    rng = random.Random(f"{name}/{seed}")
    m = CONFIGS[name]()
    place = isinstance(m, PlaceMachine)
    th1 = rng.choice([0.6, 1.0, 1.4]) if place else rng.choice([0.0, 0.0, 0.01, -0.03])
    th2 = rng.choice([0.0, 0.2, -0.4])
    # With a mean window, dyadic torques keep the recorded means independent of
    # the interpreter (Python 3.12's sum() of floats compensates rounding).
    dy = name.startswith("place-mean")
    levels = [_level(rng, dy), _level(rng, dy)]
    t = 0.0
    records: list[Any] = []
    events: list[Any] = []
    outcomes: list[str] = []
    for k in range(STEPS):
        for i in (0, 1):
            if rng.random() < 0.06:
                levels[i] = _level(rng, dy)
        row = (t, th1, th2, levels[0] + _noise(rng, dy), levels[1] + _noise(rng, dy))
        try:
            command, event = m.step(_feed(rng, row))
        except MachineError as exc:
            outcomes.append(f"{k}: {type(exc).__name__}: {exc}")
            command, event = m.command, None
        lv = [[key, v, type(v).__name__] for key, v in m.last_values.items()]
        records.append([m.state, repr(command), repr(event), lv, m.done])
        if event is not None:
            events.append(event.to_dict())
        r1, r2 = _rates(command)
        th1 += r1 * DT + (rng.randint(-2, 2) / 1000 if rng.random() < 0.1 else 0.0)
        th2 += r2 * DT
        t += DT * rng.choice([1, 1, 1, 1, 1, 1, 0, 2, 5])
    chunks = [_digest(records[i : i + CHUNK]) for i in range(0, len(records), CHUNK)]
    return {
        "events": events,
        "final": [m.state, m.done, repr(m.command), repr(m.events)],
        "errors": outcomes[:5] + ([f"... {len(outcomes)} in all"] if len(outcomes) > 5 else []),
        "chunks": chunks,
    }


def describe_all() -> dict[str, Any]:
    """The public description of every machine configuration."""
    out: dict[str, Any] = {}
    for name, make in CONFIGS.items():
        m = make()
        out[name] = {
            "describe": m.describe(),
            "transitions": repr(m.transitions),
            "commands": repr(m.commands),
            "states": list(m.states),
            "start": [m.state, m.done, repr(m.events), repr(m.last_values), repr(m.command)],
        }
    return out


def _outcome(fn: Callable[[], Any]) -> str:
    try:
        result = fn()
    except Exception as exc:  # the type and message are what is recorded
        return f"{type(exc).__name__}: {exc}"
    if isinstance(result, ArmSample):
        kinds = [type(getattr(result, f.name)).__name__ for f in dataclasses.fields(result)]
        return f"ok: {result!r} {kinds}"
    return f"ok: {result!r}"


def _arming_raises_once() -> list[str]:
    """The initial state's arming guard raises on the first sample only; an ungated
    edge out of it reads ``t_state``, so the machine's own entry time shows."""
    hold = ArmActions().hold
    m = ArmMachine(
        states=("a", "b"),
        initial="a",
        edges=[("a", "b", Guard("T", (_C("t_state", ">=", 0.25),)), False)],
        commands={"a": hold, "b": hold},
        terminal=("b",),
        tau_no_load_nm=0.0,
        default_dwell_s=0.0,
        dwell_s={},
        arming={"a": Guard("R", (_C("t", "<", 0.05), _C("nope", ">", 0.0)))},
    )
    rows = [(k / 10, 0.0, 0.0, 0.0, 0.0) for k in range(6)]
    return [_outcome(functools.partial(m.step, r)) for r in rows] + [repr(m.last_values)]


def sample_cases() -> dict[str, str]:
    """ArmSample / from_row / step on good and bad input."""
    nan, inf = math.nan, math.inf
    cases: dict[str, Callable[[], Any]] = {}
    fields = ("t", "theta_m1", "theta_m2", "tau_m1", "tau_m2")
    bad: list[Any] = [nan, inf, -inf, "abc", None, [1.0], "1.5", True, 3, np.float64(2.5)]
    bad += [np.int64(3), np.float32(0.1), 10**400, complex(1, 0), np.nan, -0.0]
    for i, name in enumerate(fields):
        for j, value in enumerate(bad):
            row: list[Any] = [0.5, 0.1, -0.2, 0.3, 0.4]
            row[i] = value
            cases[f"sample {name} {j}"] = functools.partial(ArmSample, *row)
    cases["nan then string"] = lambda: ArmSample(nan, "x", 0, 0, 0)  # type: ignore[arg-type]
    cases["string then nan"] = lambda: ArmSample("x", nan, 0, 0, 0)  # type: ignore[arg-type]
    cases["keywords"] = lambda: ArmSample(t=1, theta_m1=2, theta_m2=3, tau_m1=4, tau_m2=5)
    cases["too few"] = lambda: ArmSample(1.0, 2.0)  # type: ignore[call-arg]
    cases["replace nan"] = lambda: dataclasses.replace(ArmSample(1, 2, 3, 4, 5), t=nan)
    cases["replace ok"] = lambda: dataclasses.replace(ArmSample(1, 2, 3, 4, 5), tau_m2=0.5)
    cases["eq hash"] = lambda: (
        ArmSample(1, 2, 3, 4, 5) == ArmSample(1.0, 2.0, 3.0, 4.0, 5.0),
        hash(ArmSample(1, 2, 3, 4, 5)) == hash(ArmSample(1.0, 2.0, 3.0, 4.0, 5.0)),
        ArmSample(1, 2, 3, 4, 5).__dict__,
    )
    cases["frozen"] = lambda: setattr(ArmSample(1, 2, 3, 4, 5), "t", 2.0)
    rows: dict[str, Any] = {
        "4": (1, 2, 3, 4),
        "6": (1, 2, 3, 4, 5, 6),
        "scalar": 3.0,
        "none": None,
        "str": "12345",
        "gen": (float(x) for x in range(5)),
        "array": np.arange(5.0),
        "nan": (0.0, 0.0, nan, 0.0, 0.0),
        "dict": {1.0: 0, 2.0: 0, 3.0: 0, 4.0: 0, 5.0: 0},
    }
    for key, row in rows.items():
        cases[f"from_row {key}"] = functools.partial(ArmSample.from_row, row)

    def step_after(*rows: Any) -> list[str]:
        m = PickMachine()
        out = []
        for row in rows:
            out.append(_outcome(functools.partial(m.step, row)))
        out.append(repr(m.last_values))
        return out

    cases["step out of order"] = lambda: step_after(
        (1.0, 0, 0, 0, 0), (0.5, 0, 0, 0, 0), (1.0, 0, 0, 0, 0.2)
    )
    cases["step nan"] = lambda: step_after(
        (0.0, 0, 0, 0, 0), (0.1, nan, 0, 0, 0), (0.2, 0, 0, 0, 0.5)
    )
    cases["step bad rows"] = lambda: step_after(None, "12345", (1, 2), np.arange(5.0), 7)
    cases["arming raises once, then an ungated dwell"] = _arming_raises_once
    cases["run"] = lambda: PickMachine().run([(k * 0.1, 0.0, 0.0, 0.0, 0.2) for k in range(20)])
    return {k: _outcome(fn) for k, fn in cases.items()}


def _event(e: Event | None) -> str:
    """An event with its values' types, independent of numpy's scalar repr."""
    if e is None:
        return "None"
    vals = ", ".join(f"{k}={v!s}:{type(v).__name__}" for k, v in e.values.items())
    return f"{e.t!r} {e.source}->{e.target} {e.guard} {{{vals}}}"


def _generic(step: Callable[[], tuple[str, Event | None]]) -> str:
    try:
        command, event = step()
    except Exception as exc:  # the type and message are what is recorded
        return f"{type(exc).__name__}: {exc}"
    return f"ok: {command} {_event(event)}"


def generic_cases() -> dict[str, Any]:
    """The bare StateMachine on dicts of assorted value types and bad values."""
    go = Guard("G", (_C("x", ">", 1), _C("y", "==", 0.0, 0.25)), "1.0")
    back = Guard("H", (_C("x", "<", 0.0), _C("t_state", ">=", 0.5)))
    loop = Guard("L", (_C("x", "!=", 3.0, 0.5), _C("x", "<=", 10.0), _C("x", ">=", 5)))
    always = Guard("ALL", ())
    sm: StateMachine[str] = StateMachine(
        states=["A", "B", "C", "D"],
        initial="A",
        transitions=[
            Transition("A", "B", go),
            Transition("B", "B", loop),
            Transition("B", "C", back),
            Transition("C", "A", Guard("BACK", (_C("x", "<", -0.5),))),
            Transition("C", "D", Guard("Z", (_C("z", ">", 0.0),))),
            Transition("C", "A", always),
        ],
        commands={"A": "a", "B": "b", "C": "c", "D": "d"},
        terminal=["D"],
    )
    feeds: list[tuple[float, Any]] = [
        (0.0, {"x": 0, "y": 0}),
        (0.1, {"x": 2, "y": 0.25}),
        (0.2, {"x": np.float64(6.0), "t_state": 99.0}),
        (0.3, {"x": "7.5", "w": 1}),
        (0.4, {"x": 3.2}),
        (0.5, types.MappingProxyType({"x": -1.0})),
        (0.9, {"x": -2, "q": True}),
        (1.0, {"x": 1.0, "y": 0.0}),
        (1.1, {"x": 1.5, "y": np.int64(0)}),
        (1.2, {"y": 0.0}),
        (1.3, {"x": None, "y": 0.0}),
        (1.4, {"x": 5.0}),
        (1.5, {"x": -1.0}),
        (2.2, {"x": -1.0}),
        (2.3, {"x": 0.0}),
        (2.35, {"x": 2.0, "y": 0.1}),
        (2.4, {"x": 5.0}),
        (2.3, {"x": 5.0}),
        (3.0, {"x": -1.0}),
        (3.6, {"x": -1.0, "y": 1.0}),
        (3.7, {"z": 1.0}),
        (3.75, {"x": 2.0, "y": 0.0}),
        (4.3, {"x": -1.0}),
        (4.35, {"x": 0.0, "z": 1.0}),
        (4.4, {"x": 0.0, "z": 1.0}),
        (4.5, {"x": 0.0, "z": 1.0}),
    ]
    out: list[Any] = []
    for t, values in feeds:
        before = dict(values)
        out.append(_generic(functools.partial(sm.step, t, values)))
        out.append(f"{sm.state} {values == before} {sm.done}")
    out.append([_event(e) for e in sm.events])
    sm.reset()
    sm.state = "C"  # set from outside: the machine steps on from there
    out.append(_generic(lambda: sm.step(0.0, {"z": 0.0})))
    out.append(_generic(lambda: sm.step(0.1, {"z": 0.0})))
    sm.transitions = (Transition("A", "D", always),)
    out.append(_generic(lambda: sm.step(0.2, {})))
    out.append(sm.describe())
    holds = [
        _outcome(lambda: go.holds({"x": 2.0, "y": 0.0})),
        _outcome(lambda: go.holds({"x": 0.0})),
        _outcome(lambda: go.holds({"x": 2.0})),
        _outcome(lambda: always.holds({})),
    ]
    return {"steps": out, "holds": holds}


SEEDS = range(3)


def build() -> dict[str, Any]:
    """Every record (the fixture's content)."""
    return {
        "streams": {f"{name}/{s}": replay(name, s) for name in CONFIGS for s in SEEDS},
        "describe": describe_all(),
        "samples": sample_cases(),
        "generic": generic_cases(),
    }


def _fixture() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(FIXTURE.read_text())
    return data


def test_streams_reproduce_the_recorded_outputs() -> None:
    want = _fixture()["streams"]
    assert sorted(want) == sorted(f"{n}/{s}" for n in CONFIGS for s in SEEDS)
    for key, recorded in want.items():
        name, seed = key.split("/")
        got = json.loads(_canon(replay(name, int(seed))))
        assert got == recorded, key


def test_streams_visit_the_machines_states() -> None:
    """The fixture exercises the machines: most edges fire, including retries and failures."""
    seen = {
        (e["source"], e["target"], e["guard"])
        for rec in _fixture()["streams"].values()
        for e in rec["events"]
    }
    assert ("lift", "regrasp_ccw", "D0") in seen and ("lift", "failed", "D0") in seen
    assert ("lift", "lifted", "L0") in seen and ("tip_1", "failed", "X0") in seen
    assert ("regrasp_final", "lift", "A2") in seen and ("regrasp_back", "tip_back_1", "C0") in seen
    assert ("regrasp_cw", "released", "D0") in seen
    assert len(seen) >= 19


def test_descriptions_reproduce_the_recorded_ones() -> None:
    assert json.loads(_canon(describe_all())) == _fixture()["describe"]


def test_bad_samples_fail_as_recorded() -> None:
    got = sample_cases()
    want = _fixture()["samples"]
    assert sorted(got) == sorted(want)
    for key in want:
        assert got[key] == want[key], key


def test_generic_machine_reproduces_the_recorded_steps() -> None:
    assert json.loads(_canon(generic_cases())) == _fixture()["generic"]


_SIGNALS = ("a", "b", "c")
_tenths = st.integers(-20, 20).map(lambda k: k / 10)
_conditions = st.builds(
    Condition,
    st.sampled_from(_SIGNALS),
    st.sampled_from([">", ">=", "<", "<=", "==", "!="]),
    _tenths,
    st.sampled_from([0.0, 0.1, 0.5]),
)


def _outcomes(holds: Callable[[Any], Any], values: dict[str, Any]) -> str:
    try:
        return repr(bool(holds(values)))
    except MachineError as exc:
        return f"MachineError: {exc}"


@settings(max_examples=300, deadline=None)
@given(
    st.lists(_conditions, max_size=4),
    st.dictionaries(st.sampled_from(_SIGNALS), _tenths),
    st.booleans(),
)
def test_compiled_guards_equal_guard_holds(
    conditions: list[Condition], values: dict[str, float], as_ints: bool
) -> None:
    """Same result, or the same error for a missing signal, as Guard.holds."""
    from twin.fsm import compile_guard  # here: build() must run on the code before it existed

    guard = Guard("G", tuple(conditions))
    fast = compile_guard(guard, floats=True)
    assert _outcomes(fast, values) == _outcomes(guard.holds, values)
    mixed: dict[str, Any] = {
        k: (int(v) if as_ints and v == int(v) else v) for k, v in values.items()
    }
    generic = compile_guard(guard)
    assert _outcomes(generic, mixed) == _outcomes(guard.holds, mixed)


def test_guard_subclasses_keep_their_own_holds() -> None:
    class Never(Guard):
        def holds(self, values: Any) -> bool:
            return False

    from twin.fsm import compile_guard

    never = Never("N", (_C("x", ">", 0.0),))
    assert compile_guard(never) == never.holds
    sm: StateMachine[str] = StateMachine(
        states=["A", "B"],
        initial="A",
        transitions=[Transition("A", "B", never)],
        commands={"A": "a", "B": "b"},
    )
    assert sm.step(0.0, {"x": 1.0}) == ("a", None) and sm.state == "A"


def test_dataclass_subclasses_of_armsample_are_checked_too() -> None:
    @dataclasses.dataclass(frozen=True)
    class Tagged(ArmSample):
        tag: str = ""

    ok = Tagged(1, 2, 3, 4, 5, tag="x")
    assert (ok.t, type(ok.t), ok.tag) == (1.0, float, "x")
    with pytest.raises(MachineError, match="sample tau_m1 must be finite, got inf"):
        Tagged(1, 2, 3, math.inf, 5)


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        raise SystemExit("usage: python tests/test_machine_fast.py --write")
    FIXTURE.parent.mkdir(exist_ok=True)
    FIXTURE.write_text(_canon(build()) + "\n")
    print(f"wrote {FIXTURE} ({FIXTURE.stat().st_size} bytes)")
