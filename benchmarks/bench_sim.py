"""sim2d scenarios: time per step of the full twin vs a bare pymunk world, side by side.

``python benchmarks/run.py sim [PART ...] [--repeats N]``

One function per scenario (``PARTS``). Each one

1. runs the full scenario once, untimed, with ``pymunk.Space.step`` wrapped:
   the wrapper copies the space (bodies, shapes, frictions, filters, solver
   settings) at its first substep and the kinematic bodies' velocities at
   every substep;
2. builds the **bare** world from that copy: a plain ``pymunk.Space`` with the
   same bodies and shapes added in the same order, the same dt, substeps,
   iterations, slop and persistence, no collision callbacks, no readout, no
   recording; its loop only sets each kinematic body's recorded velocity when
   it changes (what the twin's kinematic driving amounts to) and calls
   ``space.step``. The bare run must end with every dynamic body bit-identical
   to the twin's (``same physics: yes``), which shows it is the same world;
3. times, interleaved ``--repeats`` times (best of N), the *whole* scenario
   call (set-up, state machine, sensing, recording, trajectory, outcome) and
   the bare stepping loop, and prints the ratio of the time per step (the
   issue's overhead goal: ≤ 1.5) and the real-time factor (simulated s per
   wall s; goal ≥ 50× for ``tipping`` and ``dynamic``).

The copy includes the joints (pivot, gear, simple motor) and the forces set on
dynamic bodies before each substep, so the servo arm is compared with its own
bare world. Each also prints the bare world stepping by Chipmunk's
``cpSpaceStep`` called directly (as the twins do where safe,
``sim2d.world_native``), the twin's ratio over both, the load average, and a
**floor**: the bare loop plus one batched arbiter query per substep and a copy
of the records into Python lists per step — the least any Python-level contact
readout costs.

* ``tipping`` — the closed-loop pick of a 60 × 200 mm, 0.3 kg box (the default
  scene of tests/test_sim_tipping.py) with its defaults (servo arm, 1 substep,
  motors read every 10 ms) and with the rigid arm; also with World's callback
  readout (``readout="callbacks"``, the reference), with the motors read every
  1 ms, with 2 substeps, and a breakdown of the (rigid arm's) per-step cost.
* ``dynamic`` — the dynamic pick of the library's aluminium 8020 bar at
  h0 = 1.2·h0_min (tests/test_sim_dynamic.py's BAR, T = 0.7 s); also with
  World's callback readout and with the wrist read every 1 ms.
* ``serpentine`` — the serpentine chain closing on a coffee-package-like
  cylinder (R = 50 mm, 0.3 kg, μ = 0.4) at palm position B with
  ``simulate_grasp``'s defaults (2 substeps, the Fig. 6.9 controller); also
  with World's callback readout. Its world changes during the run (locks
  removed, pawls added): the bare world replays those constraint changes at
  the same substeps, and the tendon torque set before each substep. The
  twin's per-pair friction ``pre_solve`` callbacks are checked during the
  capture: where they never change μ the bare world has none, else it sets
  the same per-pair μ (said in the output).

docs/sim2d-performance.md has the results.

Another scenario adds a function taking ``repeats`` and returning an exit code,
and a ``PARTS`` entry.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from collections.abc import Callable
from typing import Any

from bare_world import (  # sys.path[0]: benchmarks/
    bare_loop,
    c_loop,
    capture,
    same_physics,
)


def _timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    t0 = time.perf_counter()
    res = fn()
    return time.perf_counter() - t0, res


def compare(
    title: str,
    variants: dict[str, Callable[[], Any]],
    duration_s: Callable[[Any], float],
    repeats: int,
    *,
    dt: float = 1e-3,
) -> int:
    """Capture the first variant, then time every variant and the bare world, interleaved."""
    first = next(iter(variants.values()))
    result, cap = capture(first)
    substeps = cap.substeps = max(1, round(dt / cap.h)) if cap.h else 1
    n_steps = len(cap.velocities) / substeps
    _, bodies = bare_loop(cap)
    identical = same_physics(cap, bodies) and same_physics(cap, bare_loop(cap, native=True)[1])
    identical &= same_physics(cap, c_loop(cap)[1])
    best = {name: math.inf for name in variants}
    sim = {}  # simulated seconds of each variant (its own control may run longer)
    best_bare = best_floor = best_native = best_c = math.inf
    for _ in range(max(1, repeats)):
        for name, fn in variants.items():
            t, res = _timed(fn)
            best[name], sim[name] = min(best[name], t), duration_s(res)
        best_bare = min(best_bare, bare_loop(cap)[0])
        best_floor = min(best_floor, bare_loop(cap, readout=True)[0])
        best_native = min(best_native, bare_loop(cap, native=True)[0])
        best_c = min(best_c, c_loop(cap)[0])
    us = 1e6 / n_steps
    sim_s = duration_s(result)
    print(f"{title}: {n_steps:.0f} steps of {dt * 1e3:g} ms ({substeps} substeps, "
          f"{cap.settings['iterations']} iterations), best of {max(1, repeats)}")  # fmt: skip
    extra = f"; {cap.constraints} joints copied" if cap.constraints else ""
    print(f"  bare: same bodies, shapes and motion; same physics: "
          f"{'yes' if identical else 'NO'}; twin uses Python collision callbacks: "
          f"{'yes' if cap.callbacks else 'no'}{extra}")  # fmt: skip
    if cap.changes or cap.modified:
        print(f"  bare: {cap.notes()}")
    print(f"  {'bare pymunk':44s} {best_bare * us:7.1f} µs/step   RTF {sim_s / best_bare:6.1f}")
    print(
        f"  {'bare pymunk, C step called directly':44s} {best_native * us:7.1f} µs/step   "
        f"RTF {sim_s / best_native:6.1f}   ratio {best_native / best_bare:5.2f}"
    )
    print(
        f"  {'bare pymunk, every substep in one C loop':44s} {best_c * us:7.1f} µs/step   "
        f"RTF {sim_s / best_c:6.1f}   ratio {best_c / best_bare:5.2f}"
    )
    print(
        f"  {'floor: bare + batched arbiter copy':44s} {best_floor * us:7.1f} µs/step   "
        f"RTF {sim_s / best_floor:6.1f}   ratio {best_floor / best_bare:5.2f}"
    )
    bare_step, native_step, c_step = (v / n_steps for v in (best_bare, best_native, best_c))
    for name, t in best.items():
        step = t / (sim[name] / dt)
        print(
            f"  {name:44s} {step * 1e6:7.1f} µs/step   RTF {sim[name] / t:6.1f}   "
            f"ratio {step / bare_step:5.2f}   (over the C-step bare: {step / native_step:4.2f}, "
            f"over the C-loop bare: {step / c_step:4.2f})"
        )
    load = " / ".join(f"{v:.2f}" for v in os.getloadavg())
    print(f"  (ratio = twin / bare pymunk (Space.step) time per step, goal ≤ 1.5; RTF = simulated "
          f"s per wall s; load average 1/5/15 min: {load})")  # fmt: skip
    return 0


# --------------------------------------------------------------------------- scenarios


def tipping(repeats: int) -> int:
    """The closed-loop box pick: full twin (batched readout, and World's callbacks) vs bare."""
    from sim2d.arm_plant import TorqueSensing
    from sim2d.tipping import simulate
    from sim2d.tipping_scene import pick_scene
    from sim2d.world import SimConfig
    from twin.geometry import PlanarObject, Polygon
    from twin.quasistatic import plan_pick

    obj = PlanarObject(Polygon.box(0.06, 0.2), mass=0.3)
    r_y = 0.075 + math.sqrt(0.09**2 - 0.06**2)
    plan = plan_pick(obj, q=(-0.03, 0.075), r=(0.03, r_y), delta=0.09, mu=0.5, lift_height=0.02)
    scene = pick_scene(plan)
    first = simulate(scene, arm="rigid")
    servo = simulate(scene)
    for name, res in (("servo arm (default)", servo), ("rigid arm", first)):
        events = " ".join(e.guard for e in res.events)
        print(f"tipping, {name}: outcome {res.outcome}, events {events}")
    # each arm against its own bare world (the servo's: shafts, links, joints, weightless links)
    code = compare(
        "tipping, servo arm (the closed-loop default: 1 substep, motors read every 10 ms)",
        {
            "full twin (batched readout)": lambda: simulate(scene),
            "full twin (World callbacks readout)": lambda: simulate(scene, readout="callbacks"),
        },
        lambda res: res.duration_s,
        repeats,
    )
    code |= compare(
        "tipping, rigid arm (kinematic end-effector: 1 substep, motors read every 10 ms)",
        {
            "full twin (batched readout)": lambda: simulate(scene, arm="rigid"),
            "full twin (World callbacks readout)": lambda: simulate(
                scene, readout="callbacks", arm="rigid"
            ),
            "full twin, motors read every 1 ms": lambda: simulate(
                scene, sensing=TorqueSensing(sample_period_s=1e-3), arm="rigid"
            ),
        },
        lambda res: res.duration_s,
        repeats,
    )
    two = SimConfig(dt=1e-3, substeps=2)
    code |= compare(
        "tipping with 2 substeps",
        {
            "full twin, rigid arm (batched readout)": lambda: simulate(
                scene, config=two, arm="rigid"
            )
        },
        lambda res: res.duration_s,
        repeats,
    )
    return code | tipping_breakdown(scene, first, repeats)


def tipping_breakdown(scene: Any, first: Any, repeats: int) -> int:
    """Where the tipping twin's time goes: the plant replaying the pick's motor rates."""
    import itertools

    import numpy as np

    from sim2d.arm_plant import ArmPlant
    from sim2d.tipping import SIM_CONFIG, simulate

    tr = first.trajectory
    rates = list(zip(tr["m1.velocity"][1:].tolist(), tr["m2.velocity"][1:].tolist(), strict=True))
    n = len(rates)

    def plant() -> ArmPlant:
        return ArmPlant(scene.layout, config=SIM_CONFIG, filter_time_s=0.01)

    def steps_only() -> float:
        p = plant()
        space, ee, h = p.world.space, p.world.bodies["ee"], SIM_CONFIG.dt
        t0 = time.perf_counter()
        for _ in rates:
            ee.velocity, ee.angular_velocity = (0.0, 0.0), 0.0
            space.step(h)
        return time.perf_counter() - t0

    def stepped(record: bool, finish: bool) -> float:
        p = plant()
        step, row = p.step, p.state_row
        rows = []
        t0 = time.perf_counter()
        for r in rates:
            step(r)
            if record:
                rows.append(row())
        if finish:
            np.fromiter(itertools.chain.from_iterable(rows), dtype=np.float64, count=n * 36)
        t = time.perf_counter() - t0
        if not np.array_equal(p.world.pose("object"), first.final_object_pose):
            raise RuntimeError("the replayed motor rates did not reproduce the pick")
        return t

    def whole() -> float:
        t0 = time.perf_counter()
        simulate(scene, arm="rigid")
        return time.perf_counter() - t0

    stages = {
        "space.step + kinematic velocity (no motion)": steps_only,
        "ArmPlant.step: FK, drive, readout, torques, filter": lambda: stepped(False, False),
        "  + the 36-signal row recorded": lambda: stepped(True, False),
        "  + rows turned into arrays": lambda: stepped(True, True),
        "simulate(): + machine and sensor every 10 ms, outcome": whole,
    }
    best = {k: math.inf for k in stages}
    for _ in range(max(1, repeats)):
        for k, fn in stages.items():
            best[k] = min(best[k], fn())
    print("tipping, where the time goes (the pick's motor rates replayed, bit-identical motion):")
    for k, t in best.items():
        print(f"  {k:56s} {t / n * 1e6:6.1f} µs/step")
    return 0


def dynamic(repeats: int) -> int:
    """The dynamic pick of the 8020 bar at K = 1.2: full twin vs bare."""
    from sim2d.dynamic import DynamicSimConfig, plan_for_scale, simulate_dynamic_pick
    from twin.dynamic_mechanics import DynamicGrasp
    from twin.library import planar_object

    grasp = DynamicGrasp.on_edges(
        planar_object("t51-03-aluminum-8020"), (-0.0127, 0.25), (0.0127, 0.30), mu=0.4
    )
    plan = plan_for_scale(grasp, h0_scale=1.2, duration=0.7)
    first = simulate_dynamic_pick(plan)
    print(
        f"dynamic: outcome {first.outcome}, peak slip {first.peak_slip_m * 1e3:.2f} mm, "
        f"events {' '.join(e.guard for e in first.events)}"
    )
    cb = DynamicSimConfig(contact_readout="callbacks")
    every_ms = DynamicSimConfig(sample_period_s=1e-3)
    variants: dict[str, Callable[[], Any]] = {
        "full twin (batched readout)": lambda: simulate_dynamic_pick(plan),
        "full twin (World callbacks readout)": lambda: simulate_dynamic_pick(plan, config=cb),
        "full twin, wrist read every 1 ms": lambda: simulate_dynamic_pick(plan, config=every_ms),
    }
    return compare(
        "dynamic (8020 bar, K = 1.2; defaults: 4 substeps, wrist read every 8 ms)",
        variants,
        lambda res: res.duration_s,
        repeats,
    )


def serpentine(repeats: int) -> int:
    """The chain's grasp of a coffee-package-like cylinder at palm position B: twin vs bare."""
    from sim2d.serpentine import ChainGeometry, CylinderSpec, simulate_grasp

    spec = CylinderSpec(0.05, ChainGeometry().position_x("B"), mass_kg=0.3, mu=0.4)
    dt = 1e-3
    first, cap = capture(lambda: simulate_grasp([spec], dt=dt))
    steps = len(first.trajectory.t)
    unlocks = " ".join(f"{u.hinge}@{u.t:.3f}s" for u in first.unlocks)
    print(
        f"serpentine: outcome {first.outcome}, {steps} steps, unlocks {unlocks or '-'}, "
        f"events {' '.join(e.guard for e in first.events)}"
    )
    if len(cap.velocities) != steps * max(1, round(dt / cap.h) if cap.h else 1):
        # a step the Space.step wrapper did not see (a C path the capture does not know)
        print(f"serpentine: the capture saw {len(cap.velocities)} substeps for {steps} steps; "
              f"cannot build the bare world")  # fmt: skip
        return 1
    return compare(
        "serpentine, coffee package at B (defaults: 2 substeps, the Fig. 6.9 controller)",
        {
            "full twin (batched readout)": lambda: simulate_grasp([spec], dt=dt),
            "full twin (World callbacks readout)": lambda: simulate_grasp(
                [spec], dt=dt, contact_readout="callbacks"
            ),
        },
        lambda res: len(res.trajectory.t) * dt,
        repeats,
        dt=dt,
    )


#: Scenario name → function(repeats) -> exit code. Other sims add theirs here.
PARTS: dict[str, Callable[[int], int]] = {
    "tipping": tipping,
    "dynamic": dynamic,
    "serpentine": serpentine,
}


def main(argv: list[str]) -> int:
    """Run the named parts (default: all)."""
    ap = argparse.ArgumentParser(prog="bench_sim", description=__doc__)
    ap.add_argument("parts", nargs="*", metavar="PART", help=f"any of {', '.join(PARTS)}")
    ap.add_argument("--repeats", type=int, default=3, help="best of N runs (default 3)")
    args = ap.parse_args(argv)
    unknown = [p for p in args.parts if p not in PARTS]
    if unknown:
        ap.error(f"unknown part(s) {', '.join(unknown)}; parts are {', '.join(PARTS)}")
    code = 0
    for name in args.parts or list(PARTS):
        code |= PARTS[name](args.repeats)
    return code
