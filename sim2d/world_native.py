"""Less Python per step: Chipmunk's step and body setters called directly.

``pymunk.Space.step`` wraps the C step in Python bookkeeping (≈ 0.5 µs a call)
and every ``Body`` property goes through a Python ``__setattr__``; at 1 kHz with
substeps that is a large part of a twin's time (docs/sim2d-performance.md).
:func:`native_stepper` and :func:`body_io` call the same C functions pymunk
calls, so the physics is bit for bit the same; both fall back to the public API
if pymunk's private names change. :func:`follow` is
:meth:`sim2d.world.World.follow`'s loop.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import partial
from typing import TYPE_CHECKING, Any, cast

import pymunk

from sim2d.world_log import IS
from twin.errors import TwinInputError
from twin.geometry import FloatArray

if TYPE_CHECKING:
    from sim2d.world import World

#: Whether :func:`native_stepper` may call Chipmunk's step directly (False: always
#: ``Space.step``, e.g. for a tool that wraps it).
NATIVE_STEP = True


def native_stepper(space: pymunk.Space, *, own: set[object]) -> Callable[[float], None]:
    """A function stepping ``space`` by ``dt``: Chipmunk's ``cpSpaceStep`` itself when safe.

    ``pymunk.Space.step`` wraps the C step in Python bookkeeping (deferred adds and
    removes, post-step callbacks, a lock for callbacks that change the space),
    ≈ 0.5 µs per call. None of it is needed when nothing is pending and every
    collision handler is one of ``own`` (keys of handlers whose callbacks never
    add or remove anything), so the C step is called directly: the same call,
    the same physics, bit for bit. Otherwise, or if pymunk's private names
    change, ``space.step``. Valid while nothing is added to or removed from
    the space.
    """
    if not NATIVE_STEP:
        return space.step
    try:
        pending = space._add_later or space._remove_later or space._post_step_callbacks  # type: ignore[attr-defined]
        foreign = set(space._handlers) - own
        if pending or foreign:
            return space.step
        for b in space._bodies_to_check:  # what Space.step asserts once per added body
            if b.body_type == pymunk.Body.DYNAMIC and not (0 < b.mass < math.inf and b.moment > 0):
                raise TwinInputError(f"dynamic bodies need 0 < mass < inf and moment > 0: {b}")
        space._bodies_to_check.clear()
        from pymunk._chipmunk_cffi import lib as chipmunk

        return cast(Callable[[float], None], partial(chipmunk.cpSpaceStep, space._space))
    except AttributeError:  # pragma: no cover - another pymunk 7 release
        return space.step


#: A body's (position getter, angle getter, velocity setter, angular velocity setter).
BodyIO = tuple[
    Callable[[], Any], Callable[[], float], Callable[[tuple[float, float]], None],
    Callable[[float], None],
]  # fmt: skip


def body_io(body: pymunk.Body) -> BodyIO:
    """Direct accessors of ``body`` (the C calls behind ``Body.position`` etc.).

    The getters return objects with ``.x``/``.y`` like ``Body.position``;
    without pymunk's private names, the public properties.
    """
    try:
        from pymunk._chipmunk_cffi import lib as chipmunk

        ptr = body._body
        return (
            partial(chipmunk.cpBodyGetPosition, ptr),
            partial(chipmunk.cpBodyGetAngle, ptr),
            partial(chipmunk.cpBodySetVelocity, ptr),
            partial(chipmunk.cpBodySetAngularVelocity, ptr),
        )
    except AttributeError:  # pragma: no cover - another pymunk 7 release

        def set_vel(v: tuple[float, float]) -> None:
            body.velocity = v

        def set_omega(w: float) -> None:
            body.angular_velocity = w

        return (lambda: body.position, lambda: body.angle, set_vel, set_omega)


def body_force_setter(body: pymunk.Body) -> Callable[[tuple[float, float]], None]:
    """The C call behind ``body.force = f`` (the property without pymunk's private names)."""
    try:
        from pymunk._chipmunk_cffi import lib as chipmunk

        return cast(
            Callable[[tuple[float, float]], None], partial(chipmunk.cpBodySetForce, body._body)
        )
    except AttributeError:  # pragma: no cover - another pymunk 7 release

        def set_force(f: tuple[float, float]) -> None:
            body.force = f

        return set_force


def body_torque_setter(body: pymunk.Body) -> Callable[[float], None]:
    """The C call behind ``body.torque = t`` (the property without pymunk's private names)."""
    try:
        from pymunk._chipmunk_cffi import lib as chipmunk

        return cast(Callable[[float], None], partial(chipmunk.cpBodySetTorque, body._body))
    except AttributeError:  # pragma: no cover - another pymunk 7 release

        def set_torque(t: float) -> None:
            body.torque = t

        return set_torque


def follow(world: World, name: str, poses: FloatArray) -> None:
    """:meth:`sim2d.world.World.follow`'s loop: ``poses`` (M, 3), ``name`` a kinematic body
    of a prepared world with the batched readout."""
    body = world.bodies[name]
    tx, ty, tth = poses[:, 0].tolist(), poses[:, 1].tolist(), poses[:, 2].tolist()
    n = world.config.substeps
    dt = world.config.dt
    h = dt / n
    hooks = world._substep_hooks
    log, hist = world._log, world._history
    count, read = log.ints_count, log.read
    get_pos, get_angle, set_vel, set_omega = body_io(body)
    step = native_stepper(world.space, own=world._own_handlers)
    start = last = 0
    for k in range(len(tx)):
        p = get_pos()
        set_vel(((tx[k] - p.x) / dt, (ty[k] - p.y) / dt))
        set_omega((tth[k] - get_angle()) / dt)
        if hist is None:
            log.clear()
        else:
            start = count() // IS
        for i in range(n):
            for hook in hooks:
                hook()
            if i == n - 1:
                last = count() // IS
            step(h)
            read()
        if hist is not None:
            hist.end_step(last, count() // IS)
    if tx:
        world._start, world._last_start, world._parsed = start, last, False
        world.steps += len(tx)
        world.time = world.steps * dt
