"""The tipping twin's steps between two motor readings in C (``sim2d._armstep``).

:func:`sim2d.arm_advance.advance` runs ``ArmPlant.step`` + ``state_row`` for
``n`` steps at constant rates in one Python loop; what is left of it per 1 ms
step (the drive, the contact parse, τ = −Jᵀ f, the low-pass, the 36-float row,
≈ 9 µs) is larger than the physics step itself (≈ 5 µs). The C extension
``sim2d/_armstep.c`` runs the same arithmetic in the same order, calling
pymunk's own compiled Chipmunk functions (through their addresses in pymunk's
cffi library), and writes the rows into a :class:`RowBuffer`. Every row and the
plant's state after it are bit-identical to the Python loop's
(tests/test_sim_arm_native.py).

:func:`native_arm` gives a plant's :class:`NativeArm`, or ``None`` — and the
caller steps in Python — when the extension was not built (no C compiler at
install time), when :data:`NATIVE` is off, for the callbacks readout, or when
the world is not one the C loop knows (extra substep hooks, foreign collision
handlers, another pymunk's private names).

The context (``CONTEXT_FIELDS``, 8 bytes each) and the state (``S_*``) are laid
out as in the C file; the extension reports its sizes and :func:`native_arm`
checks them.
"""

from __future__ import annotations

import ctypes
import itertools
import math
import struct
from collections.abc import Callable, Sequence
from functools import partial
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from sim2d.world_native import native_stepper
from twin.geometry import FloatArray

if TYPE_CHECKING:
    from sim2d.arm_plant import ArmPlant

_armstep: ModuleType | None
try:
    import sim2d._armstep as _armstep
except ImportError:  # built without a C compiler: the Python loop
    _armstep = None

#: Whether :func:`native_arm` may use the C loop (False: always Python, e.g. to compare).
NATIVE = True

Row = tuple[float, ...]
#: Floats per recorded row (``sim2d.tipping.signal_names``).
WIDTH = 36

#: The Chipmunk functions the C loop calls, in context order.
FUNCTIONS = (
    "cpSpaceStep",
    "cpSpaceEachCachedArbiter",
    "cpArbiterGetBodies",
    "cpArbiterTotalImpulse",
    "cpArbiterGetNormal",
    "cpArbiterGetCount",
    "cpArbiterGetPointA",
    "cpArbiterGetPointB",
    "cpBodyGetPosition",
    "cpBodyGetAngle",
    "cpBodySetVelocity",
    "cpBodySetAngularVelocity",
    "cpBodySetForce",
)
#: The context after the functions: pointers, integers, floats.
POINTERS = ("space", "object", "ee", "static_body", "shaft1", "shaft2", "link")
INTEGERS = ("servo", "substeps")
FLOATS = (
    "dt", "zero1", "zero2", "link_m", "offset", "base_x", "base_y", "ax", "ay", "bx", "by",
    "alpha", "lift_ee_x", "lift_ee_y", "lift_link_x", "lift_link_y",
)  # fmt: skip
CONTEXT_FIELDS = FUNCTIONS + POINTERS + INTEGERS + FLOATS
_CONTEXT = struct.Struct(f"@{len(FUNCTIONS) + len(POINTERS)}P{len(INTEGERS)}q{len(FLOATS)}d")

# State indices (the C file's enum).
S_C1, S_TH1, S_RATE1, S_X, S_FP, S_L1, S_F1, S_Q = 0, 2, 4, 6, 9, 13, 15, 17
S_CONTACTS, S_PRESENT, S_ROWS, S_R1, S_OFF1, S_FELL = 21, 22, 25, 43, 45, 47
S_SIZE = 48
_STATE = struct.Struct(f"@{S_SIZE}d")
_IN = struct.Struct("@21d")  # c1 … q2y, the plant's state before a run of steps
_RUN = struct.Struct("@5d")  # r1, r2, off1, off2, fell below
_ENTITIES = ("p1", "p2", "ground")


class RowBuffer:
    """The recorded rows: a growing float64 array the C loop writes into, plus rows
    appended from Python (:attr:`rows`, kept in order: they are copied into the
    array before the C loop writes more)."""

    def __init__(self, capacity: int = 1024, width: int = WIDTH) -> None:
        self.width = width
        self.rows: list[Row] = []
        self._buf = np.empty((max(1, int(capacity)), width), dtype=np.float64)
        self._addr = int(self._buf.ctypes.data)
        self._n = 0

    def __len__(self) -> int:
        return self._n + len(self.rows)

    def append(self, row: Row) -> None:
        """Add one row from Python."""
        self.rows.append(row)

    def last(self) -> Sequence[float]:
        """The newest row (a view of the array when the C loop wrote it)."""
        if self.rows:
            return self.rows[-1]
        return self._buf[self._n - 1]  # type: ignore[no-any-return]

    def _flush(self) -> None:
        rows = self.rows
        if rows:
            k = len(rows)
            self._grow(k)
            flat = itertools.chain.from_iterable(rows)
            data = np.fromiter(flat, dtype=np.float64, count=k * self.width)
            self._buf[self._n : self._n + k] = data.reshape(k, self.width)
            self._n += k
            rows.clear()

    def _grow(self, k: int) -> None:
        need = self._n + k
        if need > len(self._buf):
            bigger = np.empty((max(need, 2 * len(self._buf)), self.width), dtype=np.float64)
            bigger[: self._n] = self._buf[: self._n]
            self._buf = bigger
            self._addr = int(bigger.ctypes.data)

    def reserve(self, k: int) -> int:
        """Room for ``k`` more rows; the address (int) of the first (commit with :meth:`commit`)."""
        self._flush()
        self._grow(k)
        return self._addr + self._n * self.width * 8

    def commit(self, k: int) -> None:
        """``k`` rows were written at the last :meth:`reserve`'s address."""
        self._n += k

    def array(self) -> FloatArray:
        """Every row, (N, width): a view of the buffer (the pages of rows never written
        are never touched, so they cost no memory)."""
        self._flush()
        return self._buf[: self._n]


def _address(ffi: Any, cdata: Any) -> int:
    return int(ffi.cast("uintptr_t", cdata))


class NativeArm:
    """A plant's C stepping (module docstring); made by :func:`native_arm`."""

    def __init__(self, plant: ArmPlant, context: bytes, step: Callable[..., int]) -> None:
        """``step``: the extension's ``advance``; ``context`` packed for ``plant``."""
        self.plant = plant
        self._context = ctypes.create_string_buffer(context, len(context))
        self._state = (ctypes.c_double * S_SIZE)()
        self._ctx_addr = ctypes.addressof(self._context)
        self._st_addr = ctypes.addressof(self._state)
        self._call = partial(step, self._ctx_addr, self._st_addr)

    def advance(
        self,
        rates: tuple[float, float],
        n: int,
        rows: RowBuffer,
        *,
        fell_below: float,
        targets: tuple[FloatArray, FloatArray] | None = None,
        offsets: tuple[float, float] = (0.0, 0.0),
    ) -> int:
        """Step ``n`` times at ``rates`` (rad/s), or towards ``targets`` (two float64 arrays
        of ``n`` motor angles, plus ``offsets``: the open loop's rates, as
        :func:`sim2d.tipping._open_loop`); rows into ``rows``. Stops after the first step
        whose object is not finite or below ``fell_below`` (m); returns the steps taken."""
        p = self.plant
        st = self._state
        _IN.pack_into(
            st, 0, *p._command, *p._theta, *p._rates, *p._ee, *p._fp, *p._load, *p._filtered,
            *p._finger_forces,
        )  # fmt: skip
        _RUN.pack_into(
            st, S_R1 * 8, float(rates[0]), float(rates[1]), offsets[0], offsets[1], fell_below
        )
        t1 = t2 = None
        if targets is not None:
            a, b = targets
            if not (a.dtype == b.dtype == np.float64 and len(a) >= n and len(b) >= n):
                raise ValueError("targets must be two float64 arrays of at least n angles")
            a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
            t1, t2 = int(a.ctypes.data), int(b.ctypes.data)
        taken = int(self._call(rows.reserve(n), n, t1, t2))
        rows.commit(taken)
        s = _STATE.unpack_from(st)
        p._command, p._theta, p._rates = s[0:2], s[2:4], s[4:6]
        p._ee, p._fp = s[6:9], s[9:13]
        p._load, p._filtered, p._finger_forces = s[13:15], s[15:17], s[17:21]
        if s[S_CONTACTS]:
            p._contacts = {
                e: s[S_ROWS + 6 * k : S_ROWS + 6 * k + 6]
                for k, e in enumerate(_ENTITIES)
                if s[S_PRESENT + k]
            }
        w = p.world
        w.steps += taken
        w.time = w.steps * w.config.dt
        return taken


def _hooks_known(plant: ArmPlant) -> bool:
    """Whether the world's substep hooks are the ones the C loop does itself."""
    hooks = plant.world._substep_hooks
    servo = plant._servo
    if servo is None:
        return not hooks
    return len(hooks) == 1 and hooks[0] == servo._weightless


def native_arm(plant: ArmPlant) -> NativeArm | None:
    """The plant's C stepping, or ``None`` to step in Python (module docstring)."""
    if not NATIVE or _armstep is None or plant._batched is None or not _hooks_known(plant):
        return None
    w = plant.world
    step = native_stepper(w.space, own=w._own_handlers)
    if not isinstance(step, partial):  # Space.step: something pending or foreign handlers
        return None
    try:
        from pymunk._chipmunk_cffi import ffi, lib

        if ffi.sizeof("cpFloat") != 8 or ffi.sizeof("cpVect") != 16:  # pragma: no cover
            return None
        funcs = [_address(ffi, ffi.addressof(lib, name)) for name in FUNCTIONS]
        servo = plant._servo
        body = plant.world.bodies
        ptrs = [
            _address(ffi, w.space._space),
            _address(ffi, body["object"]._body),
            _address(ffi, body["ee"]._body),
            _address(ffi, w.space.static_body._body),
        ]
        if servo is not None:
            ptrs += [_address(ffi, b._body) for b in (servo.shaft1, servo.shaft2, servo.link)]
        else:
            ptrs += [0, 0, 0]
    except (AttributeError, ImportError, TypeError):  # pragma: no cover - another pymunk 7
        return None
    cfg = w.config
    dt = cfg.dt
    tf = plant.filter_time_s
    alpha = 1.0 if tf <= 0.0 else min(1.0, dt / tf)
    link, zero1, zero2, offset = plant._link
    (ax, ay), (bx, by) = plant._fingers_ee
    lift = ((0.0, 0.0), (0.0, 0.0))
    if servo is not None:
        zero1, zero2 = servo._zero1, servo._zero2
        lift = servo._lift
    floats = (
        dt, zero1, zero2, link, offset, *plant._base, ax, ay, bx, by, alpha, *lift[0], *lift[1],
    )  # fmt: skip
    ints = (1 if servo is not None else 0, int(cfg.substeps))
    context = _CONTEXT.pack(*funcs, *ptrs, *ints, *(float(v) for v in floats))
    if (_armstep.CONTEXT_SIZE, _armstep.STATE_SIZE, _armstep.ROW) != (
        len(context),
        S_SIZE,
        WIDTH,
    ):  # pragma: no cover - a stale build
        return None
    if not all(math.isfinite(v) for v in floats):  # pragma: no cover - checked upstream
        return None
    return NativeArm(plant, context, _armstep.advance)
