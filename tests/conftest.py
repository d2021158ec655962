"""Shared test helpers."""

from __future__ import annotations

import json
import subprocess
import sys
from typing import Any

import pytest


def run_cli(*args: str, check_json: bool = True) -> tuple[int, Any, str]:
    """Run ``python -m twin ARGS`` in a subprocess; return (code, parsed stdout JSON, stderr)."""
    proc = subprocess.run(
        [sys.executable, "-m", "twin", *args], capture_output=True, text=True, timeout=120
    )
    out: Any = proc.stdout
    if check_json and proc.returncode == 0 and "--json" in args:
        lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
        assert len(lines) == 1, f"--json must print exactly one line, got {proc.stdout!r}"
        out = json.loads(lines[0])
    return proc.returncode, out, proc.stderr


@pytest.fixture
def cli() -> Any:
    """The :func:`run_cli` helper as a fixture."""
    return run_cli


# --------------------------------------------------------------------------- the tipping box
# (the default scene of tests/test_sim_tipping.py; tests of the tipping loops share it)


@pytest.fixture(scope="session")
def box_scene() -> Any:
    """The closed-loop pick scene of a 60 × 200 mm, 0.3 kg box, μ 0.5, δ 0.09 m."""
    import math

    from sim2d.tipping_scene import pick_scene
    from twin.geometry import PlanarObject, Polygon
    from twin.quasistatic import plan_pick

    obj = PlanarObject(Polygon.box(0.06, 0.2), mass=0.3)
    r_y = 0.075 + math.sqrt(0.09**2 - 0.06**2)
    plan = plan_pick(obj, q=(-0.03, 0.075), r=(0.03, r_y), delta=0.09, mu=0.5, lift_height=0.02)
    return pick_scene(plan)


@pytest.fixture(scope="session")
def box_rate_runs(box_scene: Any) -> list[tuple[tuple[float, float], int]]:
    """The rigid box pick's commanded rates over its first 2.5 s (approach, contact, tip),
    as (rates, steps) runs of equal commands; some runs are split across 7 steps."""
    from sim2d.tipping import simulate

    tr = simulate(box_scene, arm="rigid", max_time_s=2.5).trajectory
    cmd = list(zip(tr["m1.velocity"][1:].tolist(), tr["m2.velocity"][1:].tolist(), strict=True))
    runs: list[tuple[tuple[float, float], int]] = []
    for c in cmd:
        if runs and runs[-1][0] == c and runs[-1][1] < 7:
            runs[-1] = (c, runs[-1][1] + 1)
        else:
            runs.append((c, 1))
    return runs
