"""sim2d.serpentine_native: the chain's step in C is ChainPlant.advance in Python, bit for bit.

Every RawStep (body readings, pad and per-object forces, torque, locks), the
plant's servo and lever state, the unlocks and the world's contact readings
after each step must equal the Python path's; whole grasps (one and two
cylinders, noise, a push after the halt) must give the same trajectory,
events and outcome.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

import sim2d.serpentine_native as serpentine_native
from sim2d.serpentine import ChainGeometry, ChainPlant, CylinderSpec, simulate_grasp
from sim2d.serpentine_native import chain_native

G = ChainGeometry()


def _coffee() -> list[CylinderSpec]:
    return [CylinderSpec(0.05, G.position_x("B"), mass_kg=0.3, mu=0.4)]


@pytest.fixture
def python_only() -> Iterator[None]:
    serpentine_native.NATIVE = False
    try:
        yield
    finally:
        serpentine_native.NATIVE = True


def _script(k: int) -> bool:
    """Close, hold a while, close again: the servo's both branches."""
    return not (1800 <= k < 2100)


def test_native_step_is_the_python_step() -> None:
    ref = ChainPlant(_coffee(), geometry=G)
    ref._native = False  # the Python path
    new = ChainPlant(_coffee(), geometry=G)
    for k in range(4000):
        a, b = ref.advance(_script(k)), new.advance(_script(k))
        assert b == a, k  # the RawStep: every float, list and flag
        if k % 250 == 0 or k in (2751, 3185):
            _same_contacts(new, ref)
    assert isinstance(new._native, serpentine_native.ChainNative)
    new._native.sync_levers()
    assert new._lever == ref._lever
    for attr in ("_set_point", "_set_rate", "_close_time", "_torque", "hinge_state", "_locked"):
        assert getattr(new, attr) == getattr(ref, attr), attr
    assert new.unlock_log == ref.unlock_log and len(ref.unlock_log) >= 2
    assert (new.world.steps, new.world.time) == (ref.world.steps, ref.world.time)


def _same_contacts(new: ChainPlant, ref: ChainPlant) -> None:
    """The world's readings of the last step (its batch records) are the same."""
    got, want = new.world.contacts(), ref.world.contacts()
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert (g.a, g.b) == (w.a, w.b)
        for q in ("point", "normal", "force"):
            assert np.array_equal(getattr(g, q), getattr(w, q)), q


def _cases() -> dict[str, dict[str, Any]]:
    return {
        "coffee package at B": {"objects": _coffee()},
        "two cylinders (Table 6.3 pair 4 layout)": {
            "objects": [
                CylinderSpec(0.045, 0.03, mass_kg=0.2, mu=0.5, name="cone"),
                CylinderSpec(0.04, 0.13, mass_kg=0.3, mu=0.5, name="bottle"),
            ]
        },
        "noise and a push after the halt": {
            "objects": [CylinderSpec(0.035, G.position_x("A"), mass_kg=0.2, mu=0.3)],
            "torque_noise_nm": 0.02,
            "force_noise_n": 0.05,
            "seed": 4,
            "disturbance_n": (0.5, -0.3),
        },
    }


@pytest.mark.parametrize("case", list(_cases()))
def test_grasp_in_c_is_the_grasp_in_python(case: str) -> None:
    kw = _cases()[case]
    objects = kw.pop("objects")
    serpentine_native.NATIVE = False
    try:
        ref = simulate_grasp(objects, geometry=G, **kw)
    finally:
        serpentine_native.NATIVE = True
    got = simulate_grasp(objects, geometry=G, **kw)
    assert got.outcome == ref.outcome and got.t_halt == ref.t_halt
    assert [e.to_dict() for e in got.events] == [e.to_dict() for e in ref.events]
    assert got.unlocks == ref.unlocks and got.contacts == ref.contacts
    assert got.objects == ref.objects
    assert set(got.trajectory.signals) == set(ref.trajectory.signals)
    for name, col in ref.trajectory.signals.items():
        assert np.array_equal(got.trajectory[name], col, equal_nan=True), name
    assert np.array_equal(got.final_poses, ref.final_poses)


def test_python_step_when_native_is_off(python_only: None) -> None:
    plant = ChainPlant(_coffee(), geometry=G)
    assert chain_native(plant) is None
    plant.advance(True)
    assert plant._native is False
    assert plant.record_bodies() is None  # the recorder keeps its lists then


def test_python_step_for_the_callbacks_readout_or_a_foreign_hook() -> None:
    cb = ChainPlant(_coffee(), geometry=G, contact_readout="callbacks")
    assert chain_native(cb) is None
    hooked = ChainPlant(_coffee(), geometry=G)
    hooked.world.on_substep(lambda: None)  # the C step could not run it
    assert chain_native(hooked) is None
    assert chain_native(ChainPlant(_coffee(), geometry=G)) is not None


def test_recorded_body_rows_are_the_raw_steps_and_grow() -> None:
    plant = ChainPlant(_coffee(), geometry=G)
    rows = plant.record_bodies(capacity=3)  # grows several times
    assert rows is not None
    raws = [plant.advance(True).bodies for _ in range(50)]
    got = rows()
    assert got.shape == (50, 4 * (G.n_links + 1))
    assert np.array_equal(got, np.array(raws))
