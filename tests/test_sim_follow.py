"""sim2d.world's fast paths (World.follow, the C step) equal the slow ones, bit for bit.

``World.follow`` (the dynamic twin's loop) must equal ``drive_to`` + ``step`` per
row; :func:`sim2d.world_native.native_stepper` must only bypass ``Space.step``
when nothing needs pymunk's Python bookkeeping.
"""

from __future__ import annotations

import numpy as np
import pymunk
import pytest

from sim2d import world_native
from sim2d.world import SimConfig, SimError, World
from sim2d.world_native import native_stepper
from twin.geometry import PlanarObject, Polygon


def _world(substeps: int) -> World:
    """A box on a table, pushed and lifted by a two-finger kinematic body, with a substep hook."""
    w = World(SimConfig(dt=1e-3, substeps=substeps))
    w.add_table()
    box = w.add_object(PlanarObject(Polygon.box(0.06, 0.2), mass=0.3))
    w.add_kinematic("ee", circles=[(-0.032, 0.1), (0.032, 0.12)], radius=0.002)
    w.set_mu("object", "ee/0", 0.5)
    w.set_mu("object", "ee/1", 0.3)
    w.set_mu("object", "table", 0.6)

    def push() -> None:  # a force set before every substep (cleared by pymunk after each)
        box.force = (0.3, 0.0)

    w.on_substep(push)
    return w


def _poses(n: int) -> np.ndarray:
    k = np.arange(1, n + 1, dtype=np.float64)
    lift = np.maximum(0.0, k - 100.0)
    return np.column_stack([2e-5 * lift, 5e-5 * lift, 5e-4 * lift])


@pytest.mark.parametrize("substeps", [1, 4])
def test_follow_is_drive_to_and_step_bit_for_bit(substeps: int) -> None:
    n = 400
    poses = _poses(n)
    slow, fast = _world(substeps), _world(substeps)
    slow.record_history()
    fast.record_history()
    for pose in poses:
        slow.drive_to("ee", pose)
        slow.step()
    fast.follow("ee", poses)
    assert fast.steps == slow.steps == n and fast.time == slow.time
    for name in ("object", "ee"):
        assert np.array_equal(fast.pose_history(name), slow.pose_history(name))
    a, b = fast.contact_history("object"), slow.contact_history("object")
    assert a.keys() == b.keys() and "table" in a
    for k in a:
        assert np.array_equal(a[k], b[k], equal_nan=True)
    # the last step's readout, as contacts() gives it
    last_a = [(c.a, c.b, *c.force, *c.point) for c in fast.contacts()]
    last_b = [(c.a, c.b, *c.force, *c.point) for c in slow.contacts()]
    assert last_a == last_b and last_a


def test_follow_without_history_and_with_callbacks() -> None:
    poses = _poses(150)
    a, b = _world(2), World(SimConfig(dt=1e-3, substeps=2), readout="callbacks")
    b.add_table()
    b.add_object(PlanarObject(Polygon.box(0.06, 0.2), mass=0.3))
    b.add_kinematic("ee", circles=[(-0.032, 0.1), (0.032, 0.12)], radius=0.002)
    with pytest.raises(SimError, match="not a kinematic"):
        a.follow("object", poses)
    a.follow("ee", poses)
    b.follow("ee", poses)  # the callbacks readout: drive_to + step
    assert a.steps == b.steps == 150
    assert np.array_equal(a.pose("ee"), b.pose("ee"))


def test_native_stepper_only_when_safe() -> None:
    w = _world(1)
    w.prepare()
    space = w.space
    fast = native_stepper(space, own=w._own_handlers)
    assert fast != space.step  # nothing pending, no foreign handler: the C step
    space.on_collision(None, None, post_solve=lambda arb, sp, data: None)
    assert native_stepper(space, own=w._own_handlers) == space.step
    w2 = _world(1)
    w2.prepare()
    world_native.NATIVE_STEP = False
    try:
        assert native_stepper(w2.space, own=w2._own_handlers) == w2.space.step
    finally:
        world_native.NATIVE_STEP = True


def test_native_stepper_steps_a_new_space() -> None:
    space = pymunk.Space()
    space.gravity = (0.0, -9.81)
    body = pymunk.Body(1.0, 1.0)
    space.add(body, pymunk.Circle(body, 0.1))
    step = native_stepper(space, own=set())
    step(1e-3)
    assert body.velocity.y < 0.0  # it falls: the C step ran


def _hookless(substeps: int) -> World:
    w = World(SimConfig(dt=1e-3, substeps=substeps))
    w.add_table()
    w.add_object(PlanarObject(Polygon.box(0.06, 0.2), mass=0.3), pose=(0.0, 0.0, 0.0))
    w.add_kinematic("ee", circles=[(-0.032, 0.1), (0.032, 0.12)], radius=0.002)
    w.set_mu("object", "ee/0", 0.5)
    w.set_mu("object", "ee/1", 0.3)
    w.set_mu("object", "table", 0.6)
    return w


def _squeeze(n: int) -> np.ndarray:
    """The fingers close on the box (x), then lift and tilt it."""
    k = np.arange(1, n + 1, dtype=np.float64)
    lift = np.maximum(0.0, k - 150.0)
    return np.column_stack([np.minimum(k, 150.0) * 2e-6, 4e-5 * lift, 3e-4 * lift])


@pytest.mark.parametrize("history", [True, False])
@pytest.mark.parametrize("substeps", [1, 4])
def test_follow_in_c_is_the_python_loop(
    substeps: int, history: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    poses = _squeeze(500)
    py, c = _hookless(substeps), _hookless(substeps)
    if history:
        py.record_history()
        c.record_history()
    used: list[int] = []
    real = world_native._follow_in_c
    monkeypatch.setattr(world_native, "_follow_in_c", lambda *a: used.append(1) or real(*a))
    c.follow("ee", poses[:320])
    c.follow("ee", poses[320:])  # two calls: the bookkeeping carries over
    assert used == [1, 1]
    monkeypatch.setattr(world_native, "_follow_native", lambda *a: None)
    py.follow("ee", poses[:320])
    py.follow("ee", poses[320:])
    assert c.steps == py.steps == 500 and c.time == py.time
    for name in ("object", "ee"):
        assert np.array_equal(c.pose(name), py.pose(name))
    last_c = [(r.a, r.b, *r.force, *r.point, *r.normal) for r in c.contacts()]
    last_py = [(r.a, r.b, *r.force, *r.point, *r.normal) for r in py.contacts()]
    assert last_c == last_py and len(last_c) >= 2  # both fingers or a finger and the table
    if history:
        for name in ("object", "ee"):
            assert np.array_equal(c.pose_history(name), py.pose_history(name))
        a, b = c.contact_history("object"), py.contact_history("object")
        assert a.keys() == b.keys()
        for k in a:
            assert np.array_equal(a[k], b[k], equal_nan=True)
