"""The arm state machines' per-sample cost: ``ArmSample(...)`` + ``machine.step(sample)``.

``python benchmarks/run.py machine [--repeats N] [--passes K]``

Records the samples a closed-loop twin run feeds its machine (the pick and the
place of the 60 × 200 mm, 0.3 kg box of tests/test_sim_tipping.py, servo arm,
motors read every 10 ms, as ``sim2d.tipping.simulate`` runs them), then replays
each stream ``--passes`` times through a fresh machine of the same config and
times, interleaved and best of ``--repeats``:

* ``sample+step`` — ``machine.step(ArmSample(t, θ1, θ2, τ1, τ2))``, what
  ``sim2d.tipping._closed_loop`` pays per reading;
* ``sample`` — ``ArmSample(...)`` alone; ``step`` — ``machine.step`` on
  pre-built samples;
* ``baseline`` — building the same number of plain 5-tuples from the same
  values in the same loop (the cost of the loop itself).

It prints µs per step and the ratio of each to the baseline, so numbers from
different machines or loads compare. docs/direct-drive-arm.md has the results.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from typing import Any

import sim2d.tipping as tipping
from sim2d.tipping_scene import pick_scene
from twin.geometry import PlanarObject, Polygon
from twin.pick_fsm import ArmSample, PickMachine, PlaceMachine
from twin.quasistatic import plan_pick

Row = tuple[float, float, float, float, float]
DELTA = 0.09
Q = (-0.03, 0.075)
R = (0.03, 0.075 + math.sqrt(DELTA**2 - 0.06**2))


def _box_scene() -> Any:
    obj = PlanarObject(Polygon.box(0.06, 0.2), mass=0.3)
    plan = plan_pick(obj, q=Q, r=R, delta=DELTA, mu=0.5, lift_height=0.02, samples_per_op=16)
    return pick_scene(plan)


def record(task: str) -> tuple[list[Row], Callable[[], PickMachine | PlaceMachine]]:
    """The samples the closed-loop ``task`` feeds its machine, and a factory of that machine."""
    rows: list[Row] = []
    configs: list[Any] = []
    base = tipping.PickMachine if task == "pick" else tipping.PlaceMachine

    class Recording(base):  # type: ignore[valid-type,misc]
        def __init__(self, config: Any) -> None:
            configs.append(config)
            super().__init__(config)

        def step(self, sample: Any) -> Any:
            rows.append((sample.t, sample.theta_m1, sample.theta_m2, sample.tau_m1, sample.tau_m2))
            return super().step(sample)

    name = "PickMachine" if task == "pick" else "PlaceMachine"
    saved = getattr(tipping, name)
    setattr(tipping, name, Recording)
    try:
        res = tipping.simulate(_box_scene(), task=task)  # type: ignore[arg-type]
    finally:
        setattr(tipping, name, saved)
    path = " → ".join(e.target for e in res.events)
    print(f"{task}: {len(rows)} samples, {res.outcome}, states {path}")
    cls = PickMachine if task == "pick" else PlaceMachine
    return rows, lambda: cls(configs[0])


def _time_all(
    rows: list[Row], make: Callable[[], PickMachine | PlaceMachine], passes: int
) -> dict[str, float]:
    """Seconds for ``passes`` replays of ``rows`` by each variant."""
    machines = [make() for _ in range(passes)]
    samples = [ArmSample(*r) for r in rows]
    out: dict[str, float] = {}

    t0 = time.perf_counter()
    for _ in range(passes):
        for t, a, b, c, d in rows:
            (t, a, b, c, d)  # noqa: B018 - the baseline's only work
    out["baseline"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    for _ in range(passes):
        for t, a, b, c, d in rows:
            ArmSample(t, a, b, c, d)
    out["sample"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    for m in machines:
        step = m.step
        for s in samples:
            step(s)
    out["step"] = time.perf_counter() - t0

    machines = [make() for _ in range(passes)]
    t0 = time.perf_counter()
    for m in machines:
        step = m.step
        for t, a, b, c, d in rows:
            step(ArmSample(t, a, b, c, d))
    out["sample+step"] = time.perf_counter() - t0
    return out


def main(argv: list[str]) -> int:
    """Record the streams, time each variant, print µs per step and ratios."""
    ap = argparse.ArgumentParser(prog="bench_machine", description=__doc__)
    ap.add_argument("--repeats", type=int, default=5, help="best of N (default 5)")
    ap.add_argument("--passes", type=int, default=20, help="replays per timing (default 20)")
    args = ap.parse_args(argv)
    for task in ("pick", "place"):
        rows, make = record(task)
        best: dict[str, float] = {}
        for _ in range(args.repeats):
            for k, v in _time_all(rows, make, args.passes).items():
                best[k] = min(best.get(k, math.inf), v)
        n = len(rows) * args.passes
        base = best["baseline"]
        for k in ("sample+step", "sample", "step", "baseline"):
            us = best[k] / n * 1e6
            print(f"  {task:5s} {k:12s} {us:7.3f} µs/step  {best[k] / base:6.1f}× baseline")
    return 0
