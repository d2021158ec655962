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

import ctypes
import math
import struct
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


#: The context of the C loop (sim2d/_followstep.c): 9 functions, 6 pointers, 3 ints, 2 floats.
_FOLLOW = struct.Struct("@15P3q2d")
_FOLLOW_FUNCTIONS = (
    "cpSpaceStep",
    "cpSpaceEachCachedArbiter",
    "pmSpaceArbiterIteratorFuncBatched",
    "cpSpaceEachBody",
    "pmSpaceBodyGetIteratorFuncBatched",
    "cpBodyGetPosition",
    "cpBodyGetAngle",
    "cpBodySetVelocity",
    "cpBodySetAngularVelocity",
)


def _follow_native(world: World, body: pymunk.Body) -> tuple[Callable[..., Any], Any] | None:
    """The C loop of :func:`follow` for ``world``: ``sim2d._armstep.follow_steps`` bound to
    its context, and the context's buffer (keep it while calling); or ``None`` for the
    Python loop: no extension, :data:`NATIVE_STEP` off,
    substep hooks, a space :func:`native_stepper` would not step itself, or the
    public batch fallback."""
    from sim2d.arm_native import _armstep

    hist = world._history
    log_handles = world._log.handles
    body_handles = None if hist is None else hist.bodies.handles
    if _armstep is None or world._substep_hooks or log_handles is None:
        return None
    if hist is not None and body_handles is None:
        return None
    if not isinstance(native_stepper(world.space, own=world._own_handlers), partial):
        return None
    try:
        from pymunk._chipmunk_cffi import ffi, lib

        def addr(cdata: Any) -> int:
            return int(ffi.cast("uintptr_t", cdata))

        funcs = [addr(ffi.addressof(lib, f)) for f in _FOLLOW_FUNCTIONS]
        request, ints, floats = log_handles
        body_request = 0 if body_handles is None else addr(body_handles[0])
        ptrs = [addr(world.space._space), addr(body._body), addr(request), addr(ints)]
        ptrs += [addr(floats), body_request]
    except (AttributeError, ImportError, TypeError):  # pragma: no cover - another pymunk 7
        return None
    cfg = world.config
    n = cfg.substeps
    packed = _FOLLOW.pack(*funcs, *ptrs, n, 0 if hist is None else 1, IS, cfg.dt, cfg.dt / n)
    if _armstep.FOLLOW_CONTEXT_SIZE != len(packed):  # pragma: no cover - a stale build
        return None
    ctx = ctypes.create_string_buffer(packed, len(packed))
    return partial(_armstep.follow_steps, ctypes.addressof(ctx)), ctx


def follow(world: World, name: str, poses: FloatArray) -> None:
    """:meth:`sim2d.world.World.follow`'s loop: ``poses`` (M, 3), ``name`` a kinematic body
    of a prepared world with the batched readout. In C when it can
    (``sim2d/_followstep.c``, :func:`_follow_native`): the same calls in the same order."""
    body = world.bodies[name]
    native = _follow_native(world, body) if len(poses) else None
    if native is not None:
        _follow_in_c(world, native[0], poses)
        del native  # the context lived through the call
        return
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


def _follow_in_c(world: World, native: Callable[..., Any], poses: FloatArray) -> None:
    """:func:`follow` through the C loop; the world's bookkeeping as the Python loop's."""
    import numpy as np

    tx, ty, tth = (np.ascontiguousarray(poses[:, k], dtype=np.float64) for k in range(3))
    m = len(tx)
    hist = world._history
    offsets = np.zeros(m, dtype=np.int64)
    lasts = np.zeros(m, dtype=np.int64)
    out = (int(offsets.ctypes.data), int(lasts.ctypes.data)) if hist is not None else (0, 0)
    start, last = native(int(tx.ctypes.data), int(ty.ctypes.data), int(tth.ctypes.data), m, *out)
    if hist is not None:
        hist.offsets.extend(offsets.tolist())
        hist.last_substep.extend(lasts.tolist())
    world._start, world._last_start, world._parsed = start, last, False
    world.steps += m
    world.time = world.steps * world.config.dt
