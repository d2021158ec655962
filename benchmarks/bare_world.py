"""The bare pymunk world of benchmarks/bench_sim.py: the twin's space copied, then stepped alone.

:func:`capture` runs a scenario once with ``pymunk.Space.step`` wrapped and
copies the space (bodies, shapes, frictions, filters, joints, solver settings)
at its first substep, and the kinematic bodies' velocities and the dynamic
bodies' forces and torques at every substep. ``Space.add``/``remove`` are
wrapped too: the constraints added to or removed from the space during the
run are recorded with the substep they precede; and the twin's ``pre_solve``
callbacks are watched for what they do to the friction
(benchmarks/bare_constraints.py). :func:`build_bare` makes a plain
``pymunk.Space`` from the copy; :func:`bare_loop` steps it through the same
motion from a Python loop (``Space.step``, or Chipmunk's ``cpSpaceStep``
called directly), optionally with the least contact readout any Python code
does (the floor); :func:`c_loop` steps it from C (``sim2d._armstep.replay``,
one call per stretch of substeps between constraint changes): the physics
alone. Every loop replays the constraint changes before the same substep.
:func:`same_physics` checks that a bare run ends bit-identical to the twin.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pymunk
from bare_constraints import (  # sys.path[0]: benchmarks/
    FrictionWatch,
    add_pair_friction,
    copy_constraint,
    make_constraint,
    watch_pre_solve,
)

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
        #: (substep index k, added? else removed, index into joints): before substep k
        self.changes: list[tuple[int, bool, int]] = []
        self.friction = FrictionWatch()
        self.body_index: dict[pymunk.Body, int] = {}
        self.shape_index: dict[pymunk.Shape, int] = {}
        self.joint_index: dict[pymunk.Constraint, int] = {}  # the twin's, into joints
        self.modified = 0  # constraints whose settings differ at the end (not replayed)

    def notes(self) -> str:
        """What the bare world replays beyond the copy, for the bench output."""
        added = sum(1 for _, add, _ in self.changes if add)
        return (
            f"{added} constraints added and {len(self.changes) - added} removed mid-run, "
            f"replayed at the same substeps; {self.friction.describe()}"
            + (
                f"; {self.modified} constraints' settings changed during the run (not replayed)"
                if self.modified
                else ""
            )
        )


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
    index: dict[pymunk.Body, int] = {}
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
        cap.joint_index[c] = len(cap.joints)
        cap.joints.append(copy_constraint(c, index, space.static_body))
    cap.body_index = index
    cap.shape_index = {s: i for i, s in enumerate(space.shapes)}
    handlers = getattr(space, "_handlers", {})
    cap.callbacks = any(
        h.pre_solve is not None or h.post_solve is not None for h in handlers.values()
    )


def capture(run: Callable[[], Any]) -> tuple[Any, Capture]:
    """Run ``run()`` with ``pymunk.Space.step``, ``add`` and ``remove`` wrapped (module doc)."""
    cap = Capture()
    original = pymunk.Space.step
    original_add, original_remove = pymunk.Space.add, pymunk.Space.remove
    undo: list[Callable[[], None]] = []

    def step(space: pymunk.Space, dt: float) -> None:
        if cap.space is None:
            _snapshot(space, cap)
            cap.h = dt
            undo.append(watch_pre_solve(space, cap.shape_index, cap.friction))
        if space is cap.space:
            cap.velocities.append(
                tuple(
                    (b.velocity.x, b.velocity.y, b.angular_velocity) for b in cap.kinematic_bodies
                )
            )
            cap.forces.append(tuple((b.force.x, b.force.y, b.torque) for b in cap.dynamic_bodies))
        original(space, dt)

    def changed(space: pymunk.Space, objs: tuple[Any, ...], add: bool) -> None:
        if space is not cap.space or not objs:
            return
        if space._locked:  # type: ignore[attr-defined]
            if add:  # deferred: Space.step adds it at its end, through add() again
                return
            raise NotImplementedError("the bare copy cannot replay a removal inside a step")
        for o in objs:
            if not isinstance(o, pymunk.Constraint):
                raise NotImplementedError(f"the bare copy cannot add or remove {o!r} mid-run")
            if add:
                cap.joint_index[o] = len(cap.joints)
                cap.joints.append(copy_constraint(o, cap.body_index, space.static_body))
            cap.changes.append((len(cap.velocities), add, cap.joint_index[o]))

    def add(space: pymunk.Space, *objs: Any) -> None:
        changed(space, objs, True)
        original_add(space, *objs)

    def remove(space: pymunk.Space, *objs: Any) -> None:
        changed(space, objs, False)
        original_remove(space, *objs)

    import sim2d.arm_native as arm_native
    import sim2d.serpentine_native as serpentine_native
    import sim2d.world_native as world_native

    native, native_arm = world_native.NATIVE_STEP, arm_native.NATIVE
    native_chain = serpentine_native.NATIVE
    pymunk.Space.step = step  # type: ignore[method-assign, assignment]
    pymunk.Space.add, pymunk.Space.remove = add, remove  # type: ignore[method-assign, assignment]
    # every step through the wrapper (the same physics, bit for bit: tests check it)
    world_native.NATIVE_STEP = arm_native.NATIVE = serpentine_native.NATIVE = False
    try:
        result = run()
        if cap.space is not None:
            static = cap.space.static_body
            cap.modified = sum(
                copy_constraint(c, cap.body_index, static) != cap.joints[i]
                for c, i in cap.joint_index.items()
            )
    finally:
        pymunk.Space.step = original  # type: ignore[method-assign]
        pymunk.Space.add, pymunk.Space.remove = original_add, original_remove  # type: ignore[method-assign]
        world_native.NATIVE_STEP, arm_native.NATIVE = native, native_arm
        serpentine_native.NATIVE = native_chain
        for u in undo:
            u()
    return result, cap


def build_bare(cap: Capture) -> tuple[pymunk.Space, list[pymunk.Body]]:
    """A plain space with the captured bodies and shapes (same order, same settings)."""
    space, bodies, _ = _build(cap)
    return space, bodies


def _build(cap: Capture) -> tuple[pymunk.Space, list[pymunk.Body], list[pymunk.Constraint]]:
    """:func:`build_bare`, and every constraint of the run (the later ones not added yet)."""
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
    joints = [make_constraint(j, space.static_body, bodies) for j in cap.joints]
    if cap.constraints:
        space.add(*joints[: cap.constraints])
    add_pair_friction(space, shapes, cap.friction)
    return space, bodies, joints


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
    space, bodies, joints = _build(cap)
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
    if cap.changes or any(forces):
        items: list[list[Any]] = [[] for _ in changes]
        for k, add, i in cap.changes:  # constraints added / removed before substep k
            items[k].append((space.add if add else space.remove, joints[i]))
        for k, (ch, fo) in enumerate(zip(changes, forces, strict=True)):
            items[k] += [*ch, *((b, f, t, True) for b, f, t in fo)]
        return _bare_items(space, bodies, items, cap, readout, native)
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


def _bare_items(
    space: pymunk.Space,
    bodies: list[pymunk.Body],
    changes: list[Any],
    cap: Capture,
    readout: bool,
    native: bool,
) -> tuple[float, list[pymunk.Body]]:
    """:func:`bare_loop` for a world whose dynamic bodies get forces every substep or
    whose constraints change during the run.

    Items of a substep: ``(body, force, torque, True)``, ``(body, velocity, angular
    velocity)`` or ``(space.add or space.remove, constraint)``.
    """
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
            n = len(item)
            if n == 4:
                item[0].force = item[1]
                item[0].torque = item[2]
            elif n == 3:
                item[0].velocity = item[1]
                item[0].angular_velocity = item[2]
            else:
                item[0](item[1])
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

    space, bodies, joints = _build(cap)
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
    # one C call per stretch of substeps between constraint changes (made in Python)
    todo: dict[int, list[tuple[Callable[[Any], None], pymunk.Constraint]]] = {}
    for k, add, i in cap.changes:
        todo.setdefault(k, []).append((space.add if add else space.remove, joints[i]))
    cuts = sorted({0, *todo})
    n_kin, n_dyn = len(kin), len(dyn)
    kin_p, vel_p, dyn_p, force_p = (int(a.ctypes.data) for a in (kin, vel, dyn, force))
    segments = [
        (todo.get(k0, []), (
            *fns, addr(space._space), float(cap.h), k1 - k0,
            kin_p, n_kin, vel_p + 24 * k0 * n_kin, dyn_p, n_dyn, force_p + 24 * k0 * n_dyn,
        ))
        for k0, k1 in zip(cuts, [*cuts[1:], n], strict=True)
    ]  # fmt: skip
    replay = _armstep.replay
    t0 = time.perf_counter()
    for ops, args in segments:
        for op, c in ops:
            op(c)
        replay(*args)
    return time.perf_counter() - t0, bodies
