"""sim2d.arm_advance: the closed loop's steps between readings, in one loop, are ArmPlant.step's.

:func:`sim2d.arm_advance.advance` writes out ``ArmPlant.step`` + ``state_row``
for speed; every row and the plant's state after it must be bit-identical.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim2d.arm_advance import advance
from sim2d.arm_plant import ArmPlant
from sim2d.tipping import SIM_CONFIG
from sim2d.tipping_scene import PickScene


@pytest.mark.parametrize("arm", ["servo", "rigid"])
@pytest.mark.parametrize("readout", ["batched", "callbacks"])
def test_advance_is_step_and_state_row(
    arm: str,
    readout: str,
    box_scene: PickScene,
    box_rate_runs: list[tuple[tuple[float, float], int]],
) -> None:
    layout = box_scene.layout
    ref = ArmPlant(layout, config=SIM_CONFIG, filter_time_s=0.01, arm=arm, readout=readout)  # type: ignore[arg-type]
    new = ArmPlant(layout, config=SIM_CONFIG, filter_time_s=0.01, arm=arm, readout=readout)  # type: ignore[arg-type]
    want: list[tuple[float, ...]] = []
    got: list[tuple[float, ...]] = []
    for rates, n in box_rate_runs:
        for _ in range(n):
            ref.step(rates)
            want.append(ref.state_row())
        assert advance(new, rates, n, got, fell_below=-0.5) == n
    assert np.array_equal(np.array(got), np.array(want), equal_nan=True)
    assert (
        sum(not math.isnan(r[12]) and not math.isnan(r[18]) for r in want) >= 20
    )  # both fingers on
    for attr in ("theta", "command", "rates", "load_torques", "filtered", "finger_forces"):
        assert np.array_equal(getattr(new, attr), getattr(ref, attr)), attr
    for ent in ("p1", "p2", "ground"):
        assert np.array_equal(new.contact_row(ent), ref.contact_row(ent), equal_nan=True)
    assert new.world.steps == ref.world.steps


@pytest.mark.parametrize("arm", ["servo", "rigid"])
def test_advance_stops_when_the_object_fell(arm: str, box_scene: PickScene) -> None:
    plant = ArmPlant(box_scene.layout, config=SIM_CONFIG, arm=arm)  # type: ignore[arg-type]
    rows: list[tuple[float, ...]] = []
    # a "floor" above the box: it counts as fallen at the first step
    assert advance(plant, (0.0, 0.0), 5, rows, fell_below=10.0) == 1
    assert len(rows) == 1 and plant.world.steps == 1
