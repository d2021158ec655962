"""sim2d.arm_native: the C loop (sim2d/_armstep.c) is the Python loop, bit for bit.

The tipping twin steps between two motor readings in C when the extension is
built (it is on every machine with a C compiler, so CI must have it). Every
row, the plant's state after each run of steps, the events and the outcome
must equal the Python loop's (:func:`sim2d.arm_advance.advance`, itself
checked against ``ArmPlant.step`` in tests/test_sim_arm_advance.py).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

import sim2d.arm_native as arm_native
from sim2d.arm_advance import advance
from sim2d.arm_native import RowBuffer, native_arm
from sim2d.arm_plant import ArmPlant, TorqueSensing
from sim2d.tipping import SIM_CONFIG, simulate
from sim2d.tipping_scene import PickScene
from sim2d.world import SimConfig


@pytest.fixture
def scene(box_scene: PickScene) -> PickScene:
    """The box pick of tests/conftest.py."""
    return box_scene


@pytest.fixture
def python_only() -> Iterator[None]:
    arm_native.NATIVE = False
    try:
        yield
    finally:
        arm_native.NATIVE = True


def test_the_extension_is_built() -> None:
    # CI installs a C compiler; a silently failed build would leave the twin 3-4x slower
    assert arm_native._armstep is not None
    assert arm_native._armstep.STATE_SIZE == arm_native.S_SIZE


def _same_state(a: ArmPlant, b: ArmPlant) -> None:
    for attr in ("theta", "command", "rates", "load_torques", "filtered", "finger_forces"):
        assert np.array_equal(getattr(a, attr), getattr(b, attr)), attr
    for ent in ("p1", "p2", "ground"):
        assert a.touching(ent) == b.touching(ent), ent
        assert np.array_equal(a.contact_row(ent), b.contact_row(ent), equal_nan=True), ent
    assert a.world.steps == b.world.steps
    assert a.world.time == b.world.time


@pytest.mark.parametrize("arm", ["servo", "rigid"])
def test_native_advance_is_the_python_loop(
    scene: PickScene, arm: str, box_rate_runs: list[tuple[tuple[float, float], int]]
) -> None:
    ref = ArmPlant(scene.layout, config=SIM_CONFIG, filter_time_s=0.01, arm=arm)  # type: ignore[arg-type]
    new = ArmPlant(scene.layout, config=SIM_CONFIG, filter_time_s=0.01, arm=arm)  # type: ignore[arg-type]
    native = native_arm(new)
    assert native is not None
    want: list[tuple[float, ...]] = []
    rows = RowBuffer(capacity=8)  # grows many times
    for i, (rates, n) in enumerate(box_rate_runs):
        advance(ref, rates, n, want, fell_below=-0.5)
        assert native.advance(rates, n, rows, fell_below=-0.5) == n
        if i % 97 == 0:
            _same_state(new, ref)
    got = rows.array()
    assert got.shape == (len(want), 36)
    assert np.array_equal(got, np.array(want), equal_nan=True)
    both = ~np.isnan(got[:, 12]) & ~np.isnan(got[:, 18])
    assert both.sum() >= 20  # both fingers pressed: the finger-by-distance split is exercised
    _same_state(new, ref)


@pytest.mark.parametrize("arm", ["servo", "rigid"])
def test_native_advance_stops_when_the_object_fell(scene: PickScene, arm: str) -> None:
    plant = ArmPlant(scene.layout, config=SIM_CONFIG, arm=arm)  # type: ignore[arg-type]
    native = native_arm(plant)
    assert native is not None
    rows = RowBuffer()
    # a "floor" above the box: it counts as fallen at the first step
    assert native.advance((0.0, 0.0), 5, rows, fell_below=10.0) == 1
    assert len(rows) == 1 and plant.world.steps == 1


def _cases() -> dict[str, dict[str, Any]]:
    return {
        "servo pick": {},
        "servo pick, seed 3, bias": {"seed": 3, "sensing": TorqueSensing(bias_fraction=0.2)},
        "rigid pick": {"arm": "rigid"},
        "servo place": {"task": "place"},
        "open-loop pick": {"mode": "open-loop"},
        "open-loop servo place": {"mode": "open-loop", "task": "place", "arm": "servo"},
        "rigid pick, 2 substeps, readings every 7 ms": {
            "arm": "rigid",
            "config": SimConfig(dt=1e-3, substeps=2),
            "sensing": TorqueSensing(sample_period_s=0.007),
        },
    }


@pytest.mark.parametrize("case", list(_cases()))
def test_simulate_in_c_is_simulate_in_python(scene: PickScene, case: str) -> None:
    kw = _cases()[case]
    arm_native.NATIVE = False
    try:
        ref = simulate(scene, **kw)
    finally:
        arm_native.NATIVE = True
    got = simulate(scene, **kw)
    assert got.outcome == ref.outcome
    assert got.final_state == ref.final_state
    assert [e.to_dict() for e in got.events] == [e.to_dict() for e in ref.events]
    assert set(got.trajectory.signals) == set(ref.trajectory.signals)
    for name, col in ref.trajectory.signals.items():
        assert np.array_equal(got.trajectory[name], col, equal_nan=True), name
    assert got.max_load_torque_nm == ref.max_load_torque_nm


def test_python_loop_when_native_is_off_or_unknown(scene: PickScene, python_only: None) -> None:
    assert native_arm(ArmPlant(scene.layout, config=SIM_CONFIG, arm="servo")) is None


def test_python_loop_for_callbacks_or_foreign_hooks(scene: PickScene) -> None:
    cb = ArmPlant(scene.layout, config=SIM_CONFIG, arm="rigid", readout="callbacks")
    assert native_arm(cb) is None
    hooked = ArmPlant(scene.layout, config=SIM_CONFIG, arm="rigid")
    hooked.world.on_substep(lambda: None)  # the C loop could not run it
    assert native_arm(hooked) is None
    assert native_arm(ArmPlant(scene.layout, config=SIM_CONFIG, arm="rigid")) is not None


def test_targets_must_cover_the_steps(scene: PickScene) -> None:
    plant = ArmPlant(scene.layout, config=SIM_CONFIG, arm="rigid")
    native = native_arm(plant)
    assert native is not None
    short = np.zeros(3)
    with pytest.raises(ValueError, match="targets"):
        native.advance((0.0, 0.0), 5, RowBuffer(), fell_below=-0.5, targets=(short, short))
    assert plant.world.steps == 0


def test_row_buffer_keeps_python_and_c_rows_in_order(scene: PickScene) -> None:
    plant = ArmPlant(scene.layout, config=SIM_CONFIG, arm="rigid")
    native = native_arm(plant)
    assert native is not None
    rows = RowBuffer(capacity=2)
    rows.append(plant.state_row())
    assert native.advance((0.1, 0.0), 3, rows, fell_below=-0.5) == 3
    rows.append(plant.state_row())  # after the C rows: the last step again
    assert native.advance((0.1, 0.0), 2, rows, fell_below=-0.5) == 2
    data = rows.array()
    assert data.shape == (7, 36) and len(rows) == 7
    assert np.array_equal(data[4], data[3], equal_nan=True)
    assert np.all(np.diff(data[:, 30]) >= 0.0)  # θ_M1 only grows at +0.1 rad/s
    assert np.array_equal(rows.last(), data[6], equal_nan=True)
