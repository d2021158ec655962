"""Callback-free readout of a pymunk space: arbiter and body records in flat buffers.

:class:`ArbiterLog` appends, on each :meth:`ArbiterLog.read`, one record per
active arbiter of the space (``pymunk.batch``'s arbiter query: bodies, total
impulse, normal, ≤ 2 contact points); :class:`BodyLog` appends each body's
angle and position. Both call the batch module's native iterator directly
with a reused request (``pymunk.batch.get_space_arbiters`` builds one per
call, which costs more than the query); if that private path is missing in
another pymunk 7 release they fall back to the public functions, which give
the same records.

:func:`pair_history` turns the records of many steps into per-step contact
rows with numpy, for :meth:`sim2d.world.World.contact_history`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import partial
from typing import Any, cast

import numpy as np
import pymunk
import pymunk.batch as batch

from twin.errors import TwinInputError
from twin.geometry import FloatArray

_AF = batch.ArbiterFields
#: Arbiter fields read after each substep.
ARBITER_FIELDS = (
    _AF.BODY_A_ID
    | _AF.BODY_B_ID
    | _AF.TOTAL_IMPULSE
    | _AF.NORMAL
    | _AF.CONTACT_COUNT
    | _AF.POINT_A_1
    | _AF.POINT_B_1
    | _AF.POINT_A_2
    | _AF.POINT_B_2
)
_AL = batch.get_arbiter_layout(ARBITER_FIELDS)
#: Elements per record in the int and float buffers.
IS, FS = _AL.int_stride, _AL.float_stride
#: Offsets in an int record: body a id, body b id, contact count.
IA, IB, IN = (_AL[f][0] for f in (_AF.BODY_A_ID, _AF.BODY_B_ID, _AF.CONTACT_COUNT))
#: Offsets in a float record: total impulse (x, y), normal (x, y; pymunk's, a → b),
#: point_a / point_b of contact 1 and 2 (x, y each).
FI, FN = _AL[_AF.TOTAL_IMPULSE][0], _AL[_AF.NORMAL][0]
FA1, FB1 = _AL[_AF.POINT_A_1][0], _AL[_AF.POINT_B_1][0]
FA2, FB2 = _AL[_AF.POINT_A_2][0], _AL[_AF.POINT_B_2][0]

_BF = batch.BodyFields
BODY_FIELDS = _BF.BODY_ID | _BF.ANGLE | _BF.POSITION
_BL = batch.get_body_layout(BODY_FIELDS)
#: Body float record: angle, x, y (the body's origin, as ``Body.position``).
BS = _BL.float_stride
if (_BL[_BF.ANGLE][0], _BL[_BF.POSITION][0], BS) != (0, 1, 3):  # pragma: no cover
    raise ImportError(f"unexpected pymunk.batch body layout {_BL.fields}")


class _Query:
    """One batch query appending to ``buffer``: :attr:`call` runs it (the native
    iterator with a reused request if possible, else the public function) and
    :attr:`ints` counts the int elements in the buffer."""

    def __init__(
        self,
        space: pymunk.Space,
        buffer: batch.Buffer,
        *,
        fields: Any,
        each: str,
        iterator: str,
        public: Callable[[pymunk.Space, Any, batch.Buffer], None],
    ) -> None:
        self.call: Callable[[], None]
        #: (request, int array, float array) cdata of the native query (None: public)
        self.handles: tuple[Any, Any, Any] | None = None
        self.ints: Callable[[], int]
        self.lists: Callable[[], tuple[list[int], list[float]]]
        try:
            ffi, lib = batch.ffi, batch.lib
            data = ffi.new("pmBatchedData *")
            data.fields = fields.value
            data.floatArray = buffer._float_arr
            data.intArray = buffer._int_arr
            ia, fa = buffer._int_arr, buffer._float_arr
            self.call = partial(
                getattr(lib, each), space._space, ffi.addressof(lib, iterator), data
            )
            self.ints = lambda: int(ia.num)
            unpack = ffi.unpack
            self.lists = lambda: (unpack(ia.arr, ia.num), unpack(fa.arr, fa.num))
            self.native = True
            self.handles = (data, ia, fa)
        except Exception:  # any change in pymunk's private API: use the public one
            self.call = partial(public, space, fields, buffer)
            size = np.dtype(np.uintp).itemsize
            self.ints = lambda: len(buffer.int_buf()) // size
            self.lists = lambda: (
                cast(list[int], memoryview(buffer.int_buf()).cast("P").tolist()),
                cast(list[float], memoryview(buffer.float_buf()).cast("d").tolist()),
            )
            self.native = False


class ArbiterLog:
    """Arbiter records of a space, appended by :meth:`read` (module docstring)."""

    def __init__(self, space: pymunk.Space) -> None:
        self.buffer = batch.Buffer()
        q = _Query(
            space,
            self.buffer,
            fields=ARBITER_FIELDS,
            each="cpSpaceEachCachedArbiter",
            iterator="pmSpaceArbiterIteratorFuncBatched",
            public=batch.get_space_arbiters,
        )
        #: Append the active arbiters (one record each).
        self.read = q.call
        #: Int elements in the buffer (``IS`` per record).
        self.ints_count = q.ints
        #: Every record as flat lists (ints, floats): ``IS``/``FS`` elements per record.
        self.lists = q.lists
        self.native = q.native
        #: the native query's (request, int array, float array) cdata, or None
        self.handles = q.handles

    def clear(self) -> None:
        """Forget every record."""
        self.buffer.clear()

    @property
    def count(self) -> int:
        """Records so far."""
        return self.ints_count() // IS

    def ints(self, start: int = 0) -> list[int]:
        """Int buffer from record ``start`` on, as a flat list (``IS`` per record)."""
        return cast(list[int], memoryview(self.buffer.int_buf()).cast("P")[start * IS :].tolist())

    def floats(self, start: int = 0) -> list[float]:
        """Float buffer from record ``start`` on, as a flat list (``FS`` per record)."""
        mv = memoryview(self.buffer.float_buf()).cast("d")
        return cast(list[float], mv[start * FS :].tolist())

    def arrays(self) -> tuple[np.ndarray, FloatArray]:
        """Every record: ints (R, IS) as uint64, floats (R, FS) — views of the buffer,
        valid until the next :meth:`read` or :meth:`clear`."""
        ints = np.frombuffer(self.buffer.int_buf(), dtype=np.uintp).reshape(-1, IS)
        floats = np.frombuffer(self.buffer.float_buf(), dtype=np.float64).reshape(-1, FS)
        return ints, floats


def body_query(space: pymunk.Space, buffer: batch.Buffer, fields: Any) -> _Query:
    """pymunk's body query of ``fields`` into ``buffer``, with one reused request."""
    return _Query(
        space,
        buffer,
        fields=fields,
        each="cpSpaceEachBody",
        iterator="pmSpaceBodyGetIteratorFuncBatched",
        public=batch.get_space_bodies,
    )


class BodyLog:
    """Angle and origin of every body of a space, one record per body per :meth:`read`."""

    def __init__(self, space: pymunk.Space) -> None:
        self.buffer = batch.Buffer()
        q = body_query(space, self.buffer, BODY_FIELDS)
        #: Append every body's record.
        self.read = q.call
        self._ints = q.ints
        #: the native query's (request, int array, float array) cdata, or None
        self.handles = q.handles

    def clear(self) -> None:
        """Forget every record."""
        self.buffer.clear()

    @property
    def count(self) -> int:
        """Records so far (bodies × reads)."""
        return self._ints()

    def arrays(self) -> tuple[np.ndarray, FloatArray]:
        """Copies of every record: body ids (R,) and (angle, x, y) rows (R, 3)."""
        ids = np.frombuffer(self.buffer.int_buf(), dtype=np.uintp).copy()
        floats = np.frombuffer(self.buffer.float_buf(), dtype=np.float64).reshape(-1, BS).copy()
        return ids, floats


#: A shape of a body with several part names: (label index, kind, x, y, r, shape);
#: kind "circle" (offset x, y and radius r in the body frame), "segment" or "shape".
SidePart = tuple[int, str, float, float, float, pymunk.Shape]


def side_parts(shapes: dict[int, list[pymunk.Shape]]) -> list[SidePart]:
    """The parts of one body with several part names (label index → its shapes)."""
    out: list[SidePart] = []
    for lab, group in sorted(shapes.items()):
        for sh in group:
            if isinstance(sh, pymunk.Circle):
                o = sh.offset
                out.append((lab, "circle", o.x, o.y, sh.radius, sh))
            elif isinstance(sh, pymunk.Segment):
                out.append((lab, "segment", 0.0, 0.0, sh.radius, sh))
            else:
                out.append((lab, "shape", 0.0, 0.0, 0.0, sh))
    return out


def _static(shape: pymunk.Shape) -> bool:
    body = shape.body
    return body is not None and body.body_type == pymunk.Body.STATIC


def _segment_distance(
    px: Any, py: Any, a: tuple[float, float], b: tuple[float, float], r: float
) -> Any:
    """| distance from points (px, py) to segment a-b minus its radius r | (numpy or float)."""
    ex, ey = b[0] - a[0], b[1] - a[1]
    ee = ex * ex + ey * ey
    t = ((px - a[0]) * ex + (py - a[1]) * ey) / ee if ee > 0 else 0.0 * px
    t = np.clip(t, 0.0, 1.0)
    return np.abs(np.hypot(px - a[0] - t * ex, py - a[1] - t * ey) - r)


def resolve_part(
    parts: list[SidePart], px: float, py: float, pose: tuple[float, float, float]
) -> int:
    """Label index of the shape of a several-part body on which point (px, py) lies.

    Circles: the one whose rim is nearest, ``| |p − c| − r |``, with centres from
    ``pose`` = (x, y, θ) of the body; segments of a static body likewise; other
    shapes: ``Shape.point_query``.
    """
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    best, best_d = parts[0][0], math.inf
    for lab, kind, ox, oy, r, shape in parts:
        if kind == "circle":
            d = abs(math.hypot(px - (x + c * ox - s * oy), py - (y + s * ox + c * oy)) - r)
        elif kind == "segment" and _static(shape):
            seg = cast(pymunk.Segment, shape)
            d = float(_segment_distance(px, py, (seg.a.x, seg.a.y), (seg.b.x, seg.b.y), r))
        else:
            d = abs(shape.point_query((px, py)).distance)
        if d < best_d:
            best, best_d = lab, d
    return best


def step_pairs(
    ints: list[int],
    floats: list[float],
    *,
    last: int,
    single: dict[int, str],
    multi: dict[int, list[SidePart]],
    names: list[str],
) -> dict[tuple[str, str], list[float]]:
    """One step's records summed per pair (a, b) of part names, as the callbacks did.

    ``ints``/``floats`` the step's records (flat), ``last`` the first record of
    its last substep, ``single`` body id → its part name, ``multi`` body id →
    its parts (:func:`side_parts`, label indices into ``names``). Per pair:
    [impulse x, y (on a, summed in substep order), point x, y, pymunk's normal
    x, y (a → b), 1 if it had contact points]. The geometry is that of the
    pair's record in the last substep if it has points there, else of its
    first record with points (:meth:`sim2d.world.World._post_solve`).
    """
    acc: dict[tuple[str, str], list[float]] = {}
    poses: dict[int, tuple[float, float, float]] = {}

    def resolve(body_id: int, at: int, n: int) -> str | None:
        # at = offset of this side's first point; its second point is 4 further on
        parts = multi.get(body_id)
        if parts is None:
            return None
        pose = poses.get(body_id)
        if pose is None:
            body = cast(pymunk.Body, parts[0][5].body)
            p = body.position
            pose = poses[body_id] = (p.x, p.y, body.angle)
        px, py = floats[at], floats[at + 1]
        if n == 2:
            px, py = (px + floats[at + 4]) / 2, (py + floats[at + 5]) / 2
        return names[resolve_part(parts, px, py, pose)]

    for r in range(len(ints) // IS):
        i, f = r * IS, r * FS
        a, b, n = ints[i], ints[i + 1], ints[i + 2]
        la, lb = single.get(a), single.get(b)
        if la is None or lb is None:
            if not n:  # no points, no impulse: nothing to name
                continue
            la = la if la is not None else resolve(a, f + FA1, n)
            lb = lb if lb is not None else resolve(b, f + FB1, n)
            if la is None or lb is None:
                continue
        key = (la, lb)
        s = acc.get(key)
        if s is None:
            s = acc[key] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0]
        s[0] += floats[f + FI]
        s[1] += floats[f + FI + 1]
        if n and (r >= last or not s[6]):
            px = floats[f + FA1] + floats[f + FB1]
            py = floats[f + FA1 + 1] + floats[f + FB1 + 1]
            if n == 2:
                px += floats[f + FA2] + floats[f + FB2]
                py += floats[f + FA2 + 1] + floats[f + FB2 + 1]
            s[2], s[3] = px / (2 * n), py / (2 * n)
            s[4], s[5] = floats[f + FN], floats[f + FN + 1]
            s[6] = 1
    return acc


def _resolve_many(
    parts: list[SidePart], px: FloatArray, py: FloatArray, pose: FloatArray
) -> np.ndarray:
    """:func:`resolve_part` for many points; ``pose`` (M, 3) = (angle, x, y) rows."""
    th, x, y = pose[:, 0], pose[:, 1], pose[:, 2]
    c, s = np.cos(th), np.sin(th)
    dist = np.empty((len(parts), len(px)))
    for k, (_, kind, ox, oy, r, shape) in enumerate(parts):
        if kind == "circle":
            dist[k] = np.abs(np.hypot(px - (x + c * ox - s * oy), py - (y + s * ox + c * oy)) - r)
        elif kind == "segment" and _static(shape):
            seg = cast(pymunk.Segment, shape)
            dist[k] = _segment_distance(px, py, (seg.a.x, seg.a.y), (seg.b.x, seg.b.y), r)
        else:  # slow path: one query per point, shape at its current pose
            dist[k] = [abs(shape.point_query((u, v)).distance) for u, v in zip(px, py, strict=True)]
    labels = np.array([p[0] for p in parts], dtype=np.int64)
    return labels[np.argmin(dist, axis=0)] if len(px) else np.empty(0, dtype=np.int64)


class History:
    """Every step's arbiter records (an :class:`ArbiterLog` never cleared) and body poses."""

    def __init__(self, space: pymunk.Space, log: ArbiterLog) -> None:
        self.log = log
        self.bodies = BodyLog(space)
        self.bodies.read()  # the poses at the start
        self.n_bodies = self.bodies.count
        self.offsets = [log.count]
        self.last_substep: list[int] = []

    def end_step(self, last_start: int, count: int) -> None:
        """A step ended with ``count`` arbiter records in the log, its last substep's
        from ``last_start`` on: read the poses."""
        self.offsets.append(count)
        self.last_substep.append(last_start)
        self.bodies.read()

    def _pose_rows(self) -> tuple[np.ndarray, FloatArray]:
        ids, rows = self.bodies.arrays()
        nb, reads = self.n_bodies, len(self.offsets)
        if len(ids) != nb * reads or (nb and np.any(ids.reshape(reads, nb) != ids[:nb])):
            raise TwinInputError("bodies were added to the space while its history was recorded")
        return ids[:nb], rows.reshape(reads, nb, BS)

    def poses(self, body_id: int) -> FloatArray:
        """(reads, 3) = (x, y, θ) of one body; zeros for a body not iterated (the static one)."""
        ids, rows = self._pose_rows()
        col = np.flatnonzero(ids == body_id)
        if not col.size:
            return np.zeros((len(self.offsets), 3))
        r = rows[:, int(col[0]), :]
        return np.ascontiguousarray(r[:, [1, 2, 0]])

    def pairs(
        self,
        part: int,
        *,
        single: dict[int, int],
        multi: dict[int, list[SidePart]],
        n_labels: int,
        dt: float,
    ) -> dict[int, FloatArray]:
        """:func:`pair_history` of the recorded steps, bodies mapped to label indices."""
        ints, floats = self.log.arrays()
        offsets = np.asarray(self.offsets, dtype=np.int64) - self.offsets[0]
        ints, floats = ints[offsets[0] :], floats[offsets[0] :]
        n_steps = len(offsets) - 1
        step_of = np.repeat(np.arange(n_steps), np.diff(offsets))
        n = ints[:, IN].astype(np.int64)
        body_ids, body_rows = self._pose_rows() if multi else (None, None)
        labels = []
        for col, first in ((IA, FA1), (IB, FB1)):
            ids = ints[:, col]
            lab = np.full(len(ids), -1, dtype=np.int64)
            for body, li in single.items():
                lab[ids == body] = li
            for body, parts in multi.items():
                sel = np.flatnonzero((ids == body) & (n > 0))
                if not sel.size:
                    continue
                px, py = floats[sel, first], floats[sel, first + 1]
                two = n[sel] == 2
                px = np.where(two, (px + floats[sel, first + 4]) / 2, px)
                py = np.where(two, (py + floats[sel, first + 5]) / 2, py)
                assert body_ids is not None and body_rows is not None
                cb = np.flatnonzero(body_ids == body)
                pose = (
                    body_rows[step_of[sel] + 1, int(cb[0]), :]
                    if cb.size
                    else np.zeros((sel.size, 3))
                )
                lab[sel] = _resolve_many(parts, px, py, pose)
            labels.append(lab)
        last = np.asarray(self.last_substep, dtype=np.int64) - self.offsets[0]
        in_last = np.arange(len(step_of)) >= last[step_of]
        return pair_history(
            ints, floats, step_of=step_of, in_last=in_last, label_a=labels[0],
            label_b=labels[1], part=part, n_labels=n_labels, n_steps=n_steps, dt=dt,
        )  # fmt: skip


def pair_history(
    ints: np.ndarray,
    floats: FloatArray,
    *,
    step_of: np.ndarray,
    in_last: np.ndarray,
    label_a: np.ndarray,
    label_b: np.ndarray,
    part: int,
    n_labels: int,
    n_steps: int,
    dt: float,
) -> dict[int, FloatArray]:
    """Per-step rows (n_steps, 6) of every label touching label ``part``.

    ``ints``/``floats`` (R, IS)/(R, FS) arbiter records in the order read,
    ``step_of`` (R,) their step, ``in_last`` (R,) whether a record is of its
    step's last substep, ``label_a``/``label_b`` (R,) label index of each side
    (−1: not a part). Row = (px, py, nx, ny, fx, fy): mean contact point of the
    pair's record in the last substep, or else of its first record with
    contact points (as :meth:`sim2d.world.World.contacts`), unit normal into
    ``part``, impulses of the step summed in record order over ``dt`` — the
    force on ``part`` (N); NaN point/normal and 0 force in steps without
    contact points. The arithmetic is the per-step readout's, element by
    element (:meth:`sim2d.world.World.contacts`).
    """
    on_a = label_a == part
    other = np.where(on_a, label_b, np.where(label_b == part, label_a, -1))
    keep = np.flatnonzero(other >= 0)  # records of part against another part
    other, step = other[keep], step_of[keep]
    sign = np.where(on_a[keep], 1.0, -1.0)
    n = ints[keep, IN].astype(np.int64)
    # impulses on part (negation is exact)
    jx, jy = sign * floats[keep, FI], sign * floats[keep, FI + 1]
    late_rec = in_last[keep]
    out: dict[int, FloatArray] = {}
    for lab in np.flatnonzero(np.bincount(other, minlength=n_labels)):
        mine = np.flatnonzero(other == lab)  # in record order, so steps ascend
        st = step[mine]
        # per step, summed in record order (bincount adds in input order, from 0.0)
        ix = np.bincount(st, weights=jx[mine], minlength=n_steps)
        iy = np.bincount(st, weights=jy[mine], minlength=n_steps)
        # geometry: the last record in the last substep, else the first with points
        pts = mine[n[mine] > 0]
        sp = step[pts]
        geo = np.full(n_steps, -1, dtype=np.int64)
        first = np.ones(len(pts), dtype=bool)
        first[1:] = sp[1:] != sp[:-1]
        geo[sp[first]] = pts[first]
        late = pts[late_rec[pts]]
        sl = step[late]
        final = np.ones(len(late), dtype=bool)
        final[:-1] = sl[1:] != sl[:-1]
        geo[sl[final]] = late[final]
        hit = geo >= 0
        r = geo[hit]
        fr, nr, sg = floats[keep[r]], n[r], sign[r]
        sx = fr[:, FA1] + fr[:, FB1]
        sy = fr[:, FA1 + 1] + fr[:, FB1 + 1]
        two = nr == 2
        sx = np.where(two, sx + (fr[:, FA2] + fr[:, FB2]), sx)
        sy = np.where(two, sy + (fr[:, FA2 + 1] + fr[:, FB2 + 1]), sy)
        nx, ny = -fr[:, FN], -fr[:, FN + 1]
        norm = np.maximum(np.hypot(nx, ny), 1e-300)
        rows = np.full((n_steps, 6), np.nan)
        rows[:, 4:] = 0.0
        rows[hit, 0] = sx / (2 * nr)
        rows[hit, 1] = sy / (2 * nr)
        # the normal read from b into a; into part: times the sign of the side
        rows[hit, 2] = sg * (nx / norm)
        rows[hit, 3] = sg * (ny / norm)
        rows[hit, 4] = ix[hit] / dt
        rows[hit, 5] = iy[hit] / dt
        out[int(lab)] = rows
    return out
