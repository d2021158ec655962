"""The serpentine chain's step in C (``sim2d._armstep.chain_step``).

:meth:`sim2d.serpentine_chain.ChainPlant.advance` runs, per 1 ms step, the
servo, the world's substeps (tendon torque, pushes, one batch query each), the
pair sums, the pad forces and the release levers, then reads the bodies:
≈ 12 µs of Python on ≈ 12 µs of physics. :class:`ChainNative` runs the same
arithmetic in the same order in C, calling pymunk's own compiled functions and
its batch query (whose records stay in the world's buffer, so
:meth:`BatchedWorld.contacts` reads them as before); a lock that must open is
opened by the Python code (it changes the space). Every step's
:class:`RawStep` and the plant's state are bit-identical to the Python path
(tests/test_sim_serpentine_native.py). The normals' norms call Python's
``math.hypot`` (CPython's algorithm, not libm's).

:func:`chain_native` gives ``None`` — and the plant steps in Python — when the
extension is missing, :data:`NATIVE` is off, the readout is the callbacks one,
the world has other substep hooks or steps by ``Space.step``
(:func:`sim2d.world_native.native_stepper`), pymunk's batch query is the public
fallback, or the scene exceeds the C tables (16 links, 32 bodies or labels,
128 link-object pairs, 8 pushes).
"""

from __future__ import annotations

import ctypes
import math
import struct
from collections.abc import Callable
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np

from sim2d.arm_native import _armstep
from sim2d.world_log import FI, FN, FS, IA, IB, IN, IS
from sim2d.world_native import native_stepper

if TYPE_CHECKING:
    from sim2d.serpentine_chain import ChainPlant, RawStep
    from sim2d.serpentine_world import BatchedWorld

#: Whether :func:`chain_native` may use the C step (False: always Python).
NATIVE = True

FUNCTIONS = (
    "cpSpaceStep",
    "cpSpaceEachCachedArbiter",
    "pmSpaceArbiterIteratorFuncBatched",
    "cpBodyGetPosition",
    "cpBodyGetAngle",
    "cpBodyGetAngularVelocity",
    "cpBodySetTorque",
    "cpBodyApplyForceAtWorldPoint",
)
MAX_LABELS, MAX_BODIES, MAX_PUSH, MAX_LINKS, MAX_PAIRS = 32, 32, 8, 16, 128
#: The context: functions, 5 pointers, 13 integers, 10 floats, then the tables.
_HEAD = struct.Struct(f"@{len(FUNCTIONS) + 5}P13q10d")
_TABLES = struct.Struct(f"@{MAX_BODIES}P{MAX_LABELS}Q{MAX_LABELS}q{MAX_LABELS}q")
_PUSH = struct.Struct(f"@{MAX_PUSH}P{2 * MAX_PUSH}d")  # after the tables
_N_PUSH_AT = (len(FUNCTIONS) + 5 + 5) * 8  # byte offset of n_push in the head
_PUSH_AT = _HEAD.size + _TABLES.size

# State indices (the C file's enum).
C_CLOSE, C_RELEASE, C_ERROR, C_LOCKED = 0, 5, 6, 7
C_LEVER = C_LOCKED + 16
C_PADS = C_LEVER + 16
C_PER_OBJ = C_PADS + 16
C_BODIES = C_PER_OBJ + 128
C_ROWS_N = C_BODIES + 4 * MAX_BODIES
C_SIZE = C_ROWS_N + 1
_IN = struct.Struct("@5d")  # close, set point, set rate, close time, torque


def _address(ffi: Any, cdata: Any) -> int:
    return int(ffi.cast("uintptr_t", cdata))


class ChainNative:
    """A chain plant's C step (module docstring); made by :func:`chain_native`."""

    def __init__(
        self,
        plant: ChainPlant,
        world: BatchedWorld,
        packed: tuple[bytes, bytes],
        push_bodies: Callable[[Any], int],
        step: Callable[..., Any],
    ) -> None:
        """``world`` is ``plant``'s; ``packed`` the context's head and tables;
        ``push_bodies`` a body's address; ``step`` the extension's ``chain_step``."""
        from sim2d.serpentine_chain import RawStep

        self.plant, self._world, self._raw = plant, world, RawStep
        size = _HEAD.size + _TABLES.size + _PUSH.size
        self._ctx = ctypes.create_string_buffer(packed[0] + packed[1], size)
        self._state = (ctypes.c_double * C_SIZE)()
        self._push_bodies = push_bodies
        ctx, st = ctypes.addressof(self._ctx), ctypes.addressof(self._state)
        self._call = partial(step, ctx, st, math.hypot)
        n = plant.geometry.n_links
        self._n, self._width = n, 4 * (n + len(plant.objects))
        # the body rows' recording (record_bodies); _rows_at None: not recording
        self._rows = np.empty((0, self._width))
        self._rows_at: int | None = None
        self._rows_cap = 0
        self._levers = struct.Struct(f"@{n}d")
        self.set_pushes()
        self.set_locks()
        # the servo's and the levers' state lives here from now on (the plant's
        # attributes are copies, written after every step)
        _IN.pack_into(self._state, 0, 0.0, plant._set_point, plant._set_rate,
                      plant._close_time, plant._torque)  # fmt: skip
        self._levers.pack_into(self._state, C_LEVER * 8, *plant._lever)

    def set_locks(self) -> None:
        """Tell the C step which hinges are "locked" (after the plant opened one)."""
        st, state = self._state, self.plant.hinge_state
        for k in range(self._n):
            st[C_LOCKED + k] = 1.0 if state[k] == "locked" else 0.0

    def record_bodies(self, capacity: int = 4096) -> None:
        """From the next step on, also append each step's ``RawStep.bodies`` to an array
        (read it with :meth:`body_rows`); the recorder of ``simulate_grasp`` uses it."""
        self._rows = np.empty((max(1, int(capacity)), self._width))
        self._rows_at, self._rows_cap = int(self._rows.ctypes.data), len(self._rows)
        self._state[C_ROWS_N] = 0.0

    def _grow_rows(self) -> None:
        bigger = np.empty((2 * len(self._rows), self._rows.shape[1]))
        bigger[: len(self._rows)] = self._rows
        self._rows = bigger
        self._rows_at, self._rows_cap = int(bigger.ctypes.data), len(bigger)

    def body_rows(self) -> np.ndarray:
        """The recorded body rows (steps, 4 × bodies) since :meth:`record_bodies` (a view)."""
        if self._rows_at is None:
            raise ValueError("record_bodies() was not called")
        return self._rows[: int(self._state[C_ROWS_N])]

    def sync_levers(self) -> None:
        """Copy the release levers' forces (N) into the plant's ``_lever``."""
        self.plant._lever[:] = self._levers.unpack_from(self._state, C_LEVER * 8)

    def set_pushes(self) -> None:
        """Copy the plant's pushes (:meth:`ChainPlant.push`) into the context."""
        pushes = self.plant._pushes
        bodies = [self._push_bodies(b) for b, _ in pushes]
        bodies += [0] * (MAX_PUSH - len(bodies))
        forces = [v for _, f in pushes for v in f]
        forces += [0.0] * (2 * MAX_PUSH - len(forces))
        # n_push sits in the head; the bodies and forces after the tables
        struct.pack_into("@q", self._ctx, _N_PUSH_AT, len(pushes))
        _PUSH.pack_into(self._ctx, _PUSH_AT, *bodies, *forces)

    def advance(self, close: bool) -> RawStep:
        """:meth:`ChainPlant.advance` (the same :class:`RawStep`, bit for bit)."""
        p = self.plant
        st = self._state
        st[C_CLOSE] = 1.0 if close else 0.0
        if self._rows_at is not None and st[C_ROWS_N] >= self._rows_cap:
            self._grow_rows()
        torque, p._set_point, p._set_rate, p._close_time, release, bodies, pads, per_obj = (
            self._call(self._rows_at, self._rows_cap)
        )
        p._torque = torque
        w = self._world
        w.time = (w.steps + 1) * w.config.dt
        w.steps += 1
        w._records_pending()  # the query's records are in its buffer
        if release:  # the levers live here; the plant reads them to open the lock
            self.sync_levers()
            p._open_locks()
            self.set_locks()
        return self._raw(w.time, bodies, pads, per_obj, torque, p._locked)


def chain_native(plant: ChainPlant) -> ChainNative | None:
    """The plant's C step, or ``None`` to step in Python (module docstring)."""
    from sim2d.serpentine_world import BatchedWorld

    w = plant.world
    if not NATIVE or _armstep is None or not isinstance(w, BatchedWorld):
        return None
    if w._substep_hooks != [plant._apply_loads] or w._log.handles is None:
        return None
    n, m = plant.geometry.n_links, len(plant.objects)
    labels = sorted(set(w._body_label.values()))
    bodies = [*plant.links, *(w.bodies[s.name] for s in plant.objects)]
    if n > MAX_LINKS or n * m > MAX_PAIRS or len(bodies) > MAX_BODIES:
        return None
    if len(labels) > MAX_LABELS or len(plant._pushes) > MAX_PUSH:
        return None
    if not isinstance(native_stepper(w.space, own=w._own_handlers), partial):
        return None
    if (_armstep.CHAIN_CONTEXT_SIZE, _armstep.CHAIN_STATE_SIZE) != (
        _HEAD.size + _TABLES.size + _PUSH.size,
        C_SIZE,
    ):  # pragma: no cover - a stale build
        return None
    try:
        from pymunk._chipmunk_cffi import ffi, lib

        funcs = [_address(ffi, ffi.addressof(lib, f)) for f in FUNCTIONS]
        request, ints, floats = w._log.handles
        ptrs = [_address(ffi, x) for x in (w.space._space, request, ints, floats)]
        ptrs.append(_address(ffi, plant.links[-1]._body))
        body_ptrs = [_address(ffi, b._body) for b in bodies]
    except (AttributeError, ImportError, TypeError):  # pragma: no cover - another pymunk 7
        return None
    cfg, mo, lk = w.config, plant.motor, plant.lock
    ints_ = (cfg.substeps, n, m, len(labels), len(bodies), 0, IS, FS, IA, IB, IN, FI, FN)
    floats_ = (
        cfg.dt,
        cfg.dt / cfg.substeps * cfg.substeps,  # as ChainPlant._batched_forces
        plant.geometry.open_angle_rad,
        mo.kp_nm_per_rad,
        mo.kd_nms_per_rad,
        mo.torque_limit_nm,
        mo.close_rate_rad_s,
        mo.start_ramp_s,
        plant._lever_gain,
        lk.unlock_force_n,
    )
    head = _HEAD.pack(*funcs, *ptrs, *(int(v) for v in ints_), *(float(v) for v in floats_))
    ids = {name: body_id for body_id, name in w._body_label.items()}
    part = plant._part_index
    links = [part.get(lab, (None, None))[0] for lab in labels]
    objs = [part.get(lab, (None, None))[1] for lab in labels]
    pad = MAX_LABELS - len(labels)
    tables = _TABLES.pack(
        *body_ptrs,
        *([0] * (MAX_BODIES - len(bodies))),
        *(ids[lab] for lab in labels),
        *([0] * pad),
        *(-1 if k is None else k for k in links),
        *([-1] * pad),
        *(-1 if j is None else j for j in objs),
        *([-1] * pad),
    )

    def push_body(body: Any) -> int:
        return _address(ffi, body._body)

    return ChainNative(plant, w, (head, tables), push_body, _armstep.chain_step)
