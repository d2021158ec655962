"""The bare pymunk world of benchmarks/bench_sim.py: the twin's space copied, then stepped alone.

:func:`capture` runs a scenario once with ``pymunk.Space.step`` wrapped and
copies the space (bodies, shapes, frictions, filters, joints, solver settings)
at its first substep, and the kinematic bodies' velocities and the dynamic
bodies' forces at every substep. :func:`build_bare` makes a plain
``pymunk.Space`` from the copy; :func:`bare_loop` steps it through the same
motion from a Python loop (``Space.step``, or Chipmunk's ``cpSpaceStep``
called directly), optionally with the least contact readout any Python code
does (the floor); :func:`c_loop` steps it from one C loop
(``sim2d._armstep.replay``): the physics alone. :func:`same_physics` checks
that a bare run ends bit-identical to the twin.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pymunk

Vel = tuple[float, float, float]


class Capture:
    """What the untimed run saw: the space at its first substep and every kinematic move.

    (A plain class: benchmarks/run.py loads this file outside ``sys.modules``,
    where ``dataclasses`` cannot resolve string annotations.)
    """

    def __init__(self) -> None:
        self.space: pymunk.Space | None = None
        self.bodies: list[dict[str, Any]] = []
        self.shapes: list[dict[str, Any]] = []
        self.settings: dict[str, Any] = {}
        self.kinematic: list[int] = []  # indices into bodies
        self.kinematic_bodies: list[pymunk.Body] = []  # the twin's
        self.velocities: list[tuple[Vel, ...]] = []  # per substep
        self.h = 0.0
        self.substeps = 1
        self.callbacks = False
        self.constraints = 0
        self.joints: list[dict[str, Any]] = []
        self.dynamic_bodies: list[pymunk.Body] = []  # the twin's
        self.forces: list[tuple[Vel, ...]] = []  # per substep: (fx, fy, torque) per dynamic body


def _snapshot(space: pymunk.Space, cap: Capture) -> None:
    cap.space = space
    cap.settings = {
        "gravity": tuple(space.gravity),
        "iterations": space.iterations,
        "collision_slop": space.collision_slop,
        "collision_persistence": space.collision_persistence,
        "collision_bias": space.collision_bias,
        "damping": space.damping,
    }
    index = {}
    for i, b in enumerate(space.bodies):
        index[b] = i
        cap.bodies.append(
            {
                "type": b.body_type,
                "mass": b.mass,
                "moment": b.moment,
                "cog": tuple(b.center_of_gravity),
                "position": tuple(b.position),
                "angle": b.angle,
                "velocity": tuple(b.velocity),
                "omega": b.angular_velocity,
            }
        )
        if b.body_type == pymunk.Body.KINEMATIC:
            cap.kinematic.append(i)
            cap.kinematic_bodies.append(b)
        elif b.body_type == pymunk.Body.DYNAMIC:
            cap.dynamic_bodies.append(b)
    for s in space.shapes:
        d: dict[str, Any] = {
            "body": index.get(s.body) if s.body is not None else None,  # None: static body
            "friction": s.friction,
            "elasticity": s.elasticity,
            "filter": s.filter,
            "collision_type": s.collision_type,
            "sensor": s.sensor,
        }
        if isinstance(s, pymunk.Circle):
            d.update(kind="circle", radius=s.radius, offset=tuple(s.offset))
        elif isinstance(s, pymunk.Segment):
            d.update(kind="segment", a=tuple(s.a), b=tuple(s.b), radius=s.radius)
        elif isinstance(s, pymunk.Poly):
            d.update(kind="poly", verts=[tuple(v) for v in s.get_vertices()], radius=s.radius)
        else:  # pragma: no cover - no other shape types in pymunk 7
            raise TypeError(f"cannot copy shape {s!r}")
        cap.shapes.append(d)
    cap.constraints = len(space.constraints)
    for c in space.constraints:
        j: dict[str, Any] = {
            "a": index.get(c.a),  # None: the static body
            "b": index.get(c.b),
            "max_force": c.max_force,
            "error_bias": c.error_bias,
            "max_bias": c.max_bias,
            "collide_bodies": c.collide_bodies,
        }
        if isinstance(c, pymunk.PivotJoint):
            j.update(kind="pivot", anchor_a=tuple(c.anchor_a), anchor_b=tuple(c.anchor_b))
        elif isinstance(c, pymunk.GearJoint):
            j.update(kind="gear", phase=c.phase, ratio=c.ratio)
        elif isinstance(c, pymunk.SimpleMotor):
            j.update(kind="motor", rate=c.rate)
        else:  # pragma: no cover - no other joints in the twins benchmarked here
            raise TypeError(f"cannot copy constraint {c!r}")
        cap.joints.append(j)
    handlers = getattr(space, "_handlers", {})
    cap.callbacks = any(
        h.pre_solve is not None or h.post_solve is not None for h in handlers.values()
    )


def capture(run: Callable[[], Any]) -> tuple[Any, Capture]:
    """Run ``run()`` with ``pymunk.Space.step`` wrapped (see the module docstring)."""
    cap = Capture()
    original = pymunk.Space.step

    def step(space: pymunk.Space, dt: float) -> None:
        if cap.space is None:
            _snapshot(space, cap)
            cap.h = dt
        if space is cap.space:
            cap.velocities.append(
                tuple(
                    (b.velocity.x, b.velocity.y, b.angular_velocity) for b in cap.kinematic_bodies
                )
            )
            cap.forces.append(tuple((b.force.x, b.force.y, b.torque) for b in cap.dynamic_bodies))
        original(space, dt)

    import sim2d.arm_native as arm_native
    import sim2d.world_native as world_native

    native, native_arm = world_native.NATIVE_STEP, arm_native.NATIVE
    pymunk.Space.step = step  # type: ignore[method-assign, assignment]
    # every step through the wrapper (the same physics, bit for bit: tests check it)
    world_native.NATIVE_STEP = arm_native.NATIVE = False
    try:
        result = run()
    finally:
        pymunk.Space.step = original  # type: ignore[method-assign]
        world_native.NATIVE_STEP, arm_native.NATIVE = native, native_arm
    return result, cap


def build_bare(cap: Capture) -> tuple[pymunk.Space, list[pymunk.Body]]:
    """A plain space with the captured bodies and shapes (same order, same settings)."""
    space = pymunk.Space()
    for k, v in cap.settings.items():
        setattr(space, k, v)
    bodies = []
    for d in cap.bodies:
        if d["type"] == pymunk.Body.DYNAMIC:
            b = pymunk.Body(d["mass"], d["moment"])
            b.center_of_gravity = d["cog"]
        else:
            b = pymunk.Body(body_type=d["type"])
        b.angle, b.position = d["angle"], d["position"]
        b.velocity, b.angular_velocity = d["velocity"], d["omega"]
        bodies.append(b)
    space.add(*bodies)
    shapes: list[pymunk.Shape] = []
    for d in cap.shapes:
        body = space.static_body if d["body"] is None else bodies[d["body"]]
        s: pymunk.Shape
        if d["kind"] == "circle":
            s = pymunk.Circle(body, d["radius"], d["offset"])
        elif d["kind"] == "segment":
            s = pymunk.Segment(body, d["a"], d["b"], d["radius"])
        else:
            s = pymunk.Poly(body, d["verts"], radius=d["radius"])
        s.friction, s.elasticity = d["friction"], d["elasticity"]
        s.filter, s.collision_type, s.sensor = d["filter"], d["collision_type"], d["sensor"]
        shapes.append(s)
    space.add(*shapes)
    joints: list[pymunk.Constraint] = []
    for j in cap.joints:
        a = space.static_body if j["a"] is None else bodies[j["a"]]
        b = space.static_body if j["b"] is None else bodies[j["b"]]
        c: pymunk.Constraint
        if j["kind"] == "pivot":
            c = pymunk.PivotJoint(a, b, j["anchor_a"], j["anchor_b"])
        elif j["kind"] == "gear":
            c = pymunk.GearJoint(a, b, j["phase"], j["ratio"])
        else:
            c = pymunk.SimpleMotor(a, b, j["rate"])
        c.max_force, c.error_bias, c.max_bias = j["max_force"], j["error_bias"], j["max_bias"]
        c.collide_bodies = j["collide_bodies"]
        joints.append(c)
    if joints:
        space.add(*joints)
    return space, bodies


def bare_loop(
    cap: Capture, *, readout: bool = False, native: bool = False
) -> tuple[float, list[pymunk.Body]]:
    """Step a fresh bare world through the captured motion; (wall s, its bodies).

    ``readout``: also copy the active arbiters after every substep
    (:class:`sim2d.world_log.ArbiterLog`) and into Python lists after every
    step — the least any Python-level contact readout does (the floor).
    ``native``: call Chipmunk's ``cpSpaceStep`` directly instead of
    ``Space.step`` (its Python bookkeeping skipped, as the twins do where safe).
    """
    space, bodies = build_bare(cap)
    kin = [bodies[i] for i in cap.kinematic]
    # the schedule: at substep k, the kinematic velocities that changed
    changes: list[list[tuple[pymunk.Body, tuple[float, float], float]]] = []
    prev = tuple((*cap.bodies[i]["velocity"], cap.bodies[i]["omega"]) for i in cap.kinematic)
    for vel in cap.velocities:
        changes.append(
            [(b, (v[0], v[1]), v[2]) for b, v, p in zip(kin, vel, prev, strict=True) if v != p]
        )
        prev = vel
    # body forces set before a substep (pymunk clears them after each): set them every
    # substep they are not zero, as the twin does
    dyn = [b for b in bodies if b.body_type == pymunk.Body.DYNAMIC]
    forces = [
        [(b, (f[0], f[1]), f[2]) for b, f in zip(dyn, fs, strict=True) if f != (0.0, 0.0, 0.0)]
        for fs in cap.forces
    ]
    if any(forces):
        both: list[list[Any]] = [
            [*ch, *((b, f, t, True) for b, f, t in fo)]
            for ch, fo in zip(changes, forces, strict=True)
        ]
        return _bare_forces(space, bodies, both, cap, readout, native)
    h = cap.h
    step = _stepper(space, native)
    if readout:
        from sim2d.world_log import ArbiterLog

        log = ArbiterLog(space)
        read, lists, clear = log.read, log.lists, log.clear
        per_step = cap.substeps
        t0 = time.perf_counter()
        for k, ch in enumerate(changes):
            for b, v, w in ch:
                b.velocity = v
                b.angular_velocity = w
            step(h)
            read()
            if (k + 1) % per_step == 0:
                lists()
                clear()
        return time.perf_counter() - t0, bodies
    t0 = time.perf_counter()
    for ch in changes:
        for b, v, w in ch:
            b.velocity = v
            b.angular_velocity = w
        step(h)
    return time.perf_counter() - t0, bodies


def _stepper(space: pymunk.Space, native: bool) -> Callable[[float], None]:
    if not native:
        return space.step
    from functools import partial

    from pymunk._chipmunk_cffi import lib

    space.step(0.0)  # pymunk's once-per-added-body checks, then the C step itself
    return partial(lib.cpSpaceStep, space._space)


def _bare_forces(
    space: pymunk.Space,
    bodies: list[pymunk.Body],
    changes: list[Any],
    cap: Capture,
    readout: bool,
    native: bool,
) -> tuple[float, list[pymunk.Body]]:
    """:func:`bare_loop` for a world whose dynamic bodies get forces every substep."""
    h = cap.h
    step = _stepper(space, native)
    log = None
    if readout:
        from sim2d.world_log import ArbiterLog

        log = ArbiterLog(space)
    per_step = cap.substeps
    t0 = time.perf_counter()
    for k, ch in enumerate(changes):
        for item in ch:
            if len(item) == 4:
                item[0].force = item[1]
                item[0].torque = item[2]
            else:
                item[0].velocity = item[1]
                item[0].angular_velocity = item[2]
        step(h)
        if log is not None:
            log.read()
            if (k + 1) % per_step == 0:
                log.lists()
                log.clear()
    return time.perf_counter() - t0, bodies


def same_physics(cap: Capture, bodies: list[pymunk.Body]) -> bool:
    """Whether every dynamic body of the bare world ends bit-identical to the twin's."""
    assert cap.space is not None
    ok = True
    for twin, bare in zip(list(cap.space.bodies), bodies, strict=True):
        if twin.body_type == pymunk.Body.DYNAMIC:
            ok &= tuple(twin.position) == tuple(bare.position) and twin.angle == bare.angle
    return ok


def c_loop(cap: Capture) -> tuple[float, list[pymunk.Body]]:
    """Step a fresh bare world through the captured motion in C; (wall s, its bodies)."""
    from pymunk._chipmunk_cffi import ffi, lib

    from sim2d import _armstep

    space, bodies = build_bare(cap)
    space.step(0.0)  # pymunk's once-per-added-body checks, as the C-step bare line

    def addr(cdata: Any) -> int:
        return int(ffi.cast("uintptr_t", cdata))

    fns = [
        addr(ffi.addressof(lib, name))
        for name in (
            "cpSpaceStep",
            "cpBodySetVelocity",
            "cpBodySetAngularVelocity",
            "cpBodySetForce",
            "cpBodySetTorque",
        )
    ]
    kin = np.array([addr(bodies[i]._body) for i in cap.kinematic], dtype=np.uintp)
    dyn_bodies = [b for b in bodies if b.body_type == pymunk.Body.DYNAMIC]
    dyn = np.array([addr(b._body) for b in dyn_bodies], dtype=np.uintp)
    n = len(cap.velocities)
    vel = np.ascontiguousarray(np.array(cap.velocities, dtype=np.float64).reshape(n, len(kin), 3))
    force = np.ascontiguousarray(np.array(cap.forces, dtype=np.float64).reshape(n, len(dyn), 3))
    args = (
        *fns, addr(space._space), float(cap.h), n,
        int(kin.ctypes.data), len(kin), int(vel.ctypes.data),
        int(dyn.ctypes.data), len(dyn), int(force.ctypes.data),
    )  # fmt: skip
    t0 = time.perf_counter()
    _armstep.replay(*args)
    return time.perf_counter() - t0, bodies
