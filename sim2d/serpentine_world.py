"""A :class:`sim2d.world.World` that reads contacts in one batched query per substep.

:class:`sim2d.world.World` reads contact forces through pymunk's wildcard
``pre_solve`` (per-pair friction) and ``post_solve`` (impulse, normal, points)
callbacks: two Python calls per touching shape pair per substep, plus a
``ContactPointSet`` of Python objects each. For the serpentine chain
(:mod:`sim2d.serpentine_chain`) that readout cost more than the solver.
:class:`BatchedWorld` keeps the same physics and the same readings:

* **Friction** comes from the shapes: pymunk uses the product of the two
  shapes' coefficients, so a shape pair whose μ is a product (an object with
  friction μ against parts with friction 1, exact in floating point) needs no
  callback; the few pairs that are not products get :meth:`World._pre_solve`
  through :meth:`use_pair_friction` (a handler for two collision types only).
* **Contacts**: after every substep one ``pymunk.batch.get_space_arbiters``
  call copies every active arbiter's bodies, total impulse, normal and contact
  points into a flat buffer. They are the numbers the ``post_solve`` callback
  sees (same arbiters, same shape order), checked in
  tests/test_cli_sim_serpentine.py against :class:`World` itself.
  :meth:`pair_sums` sums the impulses per pair of part names over the step
  and keeps the contact geometry (mean point, normal) of the last substep in
  which the pair touched; :meth:`contacts` turns them into
  :class:`sim2d.world.ContactReading` values (force = substep mean, as
  :meth:`World.contacts`), on demand.

Parts are named per *body* (the batch query reports bodies, not shapes), so
every body must carry one part name: put a second static part on a static
body of its own. Units SI, planar frame as :mod:`sim2d.world`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pymunk
import pymunk.batch as batch

from sim2d.world import ContactReading, SimConfig, SimError, World
from sim2d.world_log import ARBITER_FIELDS, ArbiterLog, body_query
from sim2d.world_native import native_stepper

_AF = batch.ArbiterFields
#: Arbiter fields read after each substep (int record: a, b, count; float record below):
#: the same as :class:`sim2d.world_log.ArbiterLog`'s, which reads them.
_LAYOUT = batch.get_arbiter_layout(ARBITER_FIELDS)
_FS, _IS = _LAYOUT.float_stride, _LAYOUT.int_stride
_IMP = _LAYOUT[_AF.TOTAL_IMPULSE][0]
_NRM = _LAYOUT[_AF.NORMAL][0]
_PA1, _PB1 = _LAYOUT[_AF.POINT_A_1][0], _LAYOUT[_AF.POINT_B_1][0]
_PA2, _PB2 = _LAYOUT[_AF.POINT_A_2][0], _LAYOUT[_AF.POINT_B_2][0]
_A, _B = _LAYOUT[_AF.BODY_A_ID][0], _LAYOUT[_AF.BODY_B_ID][0]
_N = _LAYOUT[_AF.CONTACT_COUNT][0]

#: Per pair (a, b) of part names over one step: impulse x, y (N·s, on part a,
#: summed over substeps), pymunk's unit normal x, y (a → b) of the last substep
#: with contact points, the number of such substeps, and that substep's record.
PairSum = list[float]


class BatchedWorld(World):
    """:class:`World` with callback-free friction and a batched contact readout."""

    def __init__(self, config: SimConfig | None = None) -> None:
        super().__init__(config, readout="batched")  # World installs no wildcard handler
        self._log = ArbiterLog(self.space)
        self._stepper: Callable[[float], None] | None = None  # set at the first step
        self._body_label: dict[int, str] = {}
        self._ints: list[int] | None = []  # None: in the query's buffer (_records)
        self._floats: list[float] = []
        self._sums: dict[tuple[str, str], PairSum] | None = {}

    def add_body(
        self,
        name: str,
        body: pymunk.Body,
        shapes: list[pymunk.Shape],
        labels: list[str] | None = None,
    ) -> None:
        """As :meth:`World.add_body`; every shape of ``body`` must share one part name."""
        names = set(labels or [name])
        known = self._body_label.get(body.id)
        if len(names) != 1 or (known is not None and {known} != names):
            raise SimError(
                f"the batched contact readout names parts per body: {name!r} would give one "
                f"body the parts {sorted(names | ({known} if known else set()))}; "
                f"put each part on a body of its own"
            )
        super().add_body(name, body, shapes, labels)
        self._body_label[body.id] = names.pop()
        self._stepper = None  # a body to check: pymunk's step, once

    def use_pair_friction(self, type_a: int, type_b: int) -> None:
        """Set μ from :meth:`World.set_mu` for shapes of collision types a and b (pre_solve)."""
        self.space.on_collision(type_a, type_b, pre_solve=self._pre_solve)
        self._own_handlers.add((type_a, type_b))  # it only sets the friction
        self._stepper = None

    def step(self) -> None:
        """Advance one ``dt`` in ``substeps``; read every arbiter after each substep.

        The step is Chipmunk's own when safe (:func:`sim2d.world_native.native_stepper`:
        nothing pending, only World's handlers; constraints may come and go between
        steps, as the chain's locks and pawls do); the query reuses one request
        (:class:`sim2d.world_log.ArbiterLog`). Same physics and records as
        ``Space.step`` + ``batch.get_space_arbiters``.
        """
        step = self._stepper
        if step is None:
            step = self._stepper = native_stepper(self.space, own=self._own_handlers)
        log = self._log
        read = log.read
        cfg = self.config
        h = cfg.dt / cfg.substeps
        hooks = self._substep_hooks
        log.clear()
        for _ in range(cfg.substeps):
            for hook in hooks:
                hook()
            step(h)
            read()  # appends the records
        self._ints, self._floats = log.lists()
        self._sums = None
        self.time = (self.steps + 1) * cfg.dt
        self.steps += 1

    def _records_pending(self) -> None:
        """A step was taken by other code (sim2d.serpentine_native) that ran the same
        query: its records are in the buffer; :meth:`_records` reads them on demand."""
        self._ints = None
        self._sums = None

    def _records(self) -> tuple[list[int], list[float]]:
        """The last step's arbiter records (ints, floats), as flat lists."""
        if self._ints is None:
            self._ints, self._floats = self._log.lists()
        return self._ints, self._floats

    def pair_sums(self) -> dict[tuple[str, str], PairSum]:
        """Readings of the last step per pair (a, b) of part names (see :data:`PairSum`)."""
        if self._sums is not None:
            return self._sums
        sums: dict[tuple[str, str], PairSum] = {}
        label = self._body_label
        ints, floats = self._records()
        # records in substep order: a later substep's normal replaces an earlier one
        for r in range(len(ints) // _IS):
            i, f = r * _IS, r * _FS
            key = (label[ints[i + _A]], label[ints[i + _B]])
            acc = sums.get(key)
            if acc is None:
                acc = sums[key] = [0.0, 0.0, 0.0, 0.0, 0, -1]
            acc[0] += floats[f + _IMP]
            acc[1] += floats[f + _IMP + 1]
            if ints[i + _N]:
                acc[2] = floats[f + _NRM]
                acc[3] = floats[f + _NRM + 1]
                acc[4] += 1
                acc[5] = r
        self._sums = sums
        return sums

    def contacts(self) -> list[ContactReading]:
        """Contacts during the last step, as :meth:`World.contacts`: force on ``a`` from
        ``b`` (substep mean, N), unit normal from ``b`` into ``a`` and mean contact point
        (m) of the last substep with contact."""
        out: list[ContactReading] = []
        cfg = self.config
        ints, floats = self._records()
        for (la, lb), s in sorted(self.pair_sums().items()):
            if not s[4]:
                continue
            f, n = int(s[5]) * _FS, ints[int(s[5]) * _IS + _N]
            pts = [(_PA1, _PB1), (_PA2, _PB2)][:n]
            px = sum(floats[f + a] + floats[f + b] for a, b in pts) / (2 * n)
            py = sum(floats[f + a + 1] + floats[f + b + 1] for a, b in pts) / (2 * n)
            force = np.array([s[0], s[1]]) / (cfg.dt / cfg.substeps * cfg.substeps)
            normal = -np.array([s[2], s[3]])
            normal /= max(float(np.hypot(normal[0], normal[1])), 1e-300)
            out.append(
                ContactReading(a=la, b=lb, point=np.array([px, py]), normal=normal, force=force)
            )
        return out


_BF = batch.BodyFields
#: Body fields read per step: float record (angle, x, y, ω) per body.
BODY_FIELDS = _BF.BODY_ID | _BF.ANGLE | _BF.POSITION | _BF.ANGULAR_VELOCITY
_BODY_LAYOUT = batch.get_body_layout(BODY_FIELDS)
_BODY_STRIDE = _BODY_LAYOUT.float_stride
if (
    _BODY_STRIDE != 4
    or _BODY_LAYOUT[_BF.ANGLE][0] != 0
    or _BODY_LAYOUT[_BF.POSITION][0] != 1
    or _BODY_LAYOUT[_BF.ANGULAR_VELOCITY][0] != 3
):  # pragma: no cover - guards against a pymunk layout change
    raise ImportError(f"unexpected pymunk.batch body layout {_BODY_LAYOUT.fields}")


class BodyReader:
    """Reads (angle, x, y, ω) of chosen bodies of a space in one batched query.

    ``bodies`` fixes the order of the result; ``x, y`` is the body's origin
    (``Body.position``), angles rad, ω rad/s — the values of the Body properties.
    """

    def __init__(self, space: pymunk.Space, bodies: list[pymunk.Body]) -> None:
        self.space = space
        self._want = [b.id for b in bodies]
        self._ids: list[int] = []
        self._rows: list[int] = []
        self._buf = batch.Buffer()
        q = body_query(space, self._buf, BODY_FIELDS)
        self._query, self._lists = q.call, q.lists

    def read(self) -> list[float]:
        """Flat list ``[angle, x, y, ω] * len(bodies)``, in the order given."""
        self._buf.clear()
        self._query()
        ids, floats = self._lists()
        if ids != self._ids:  # bodies were added or removed: map again
            row = {b: r for r, b in enumerate(ids)}
            self._ids = ids
            self._rows = [_BODY_STRIDE * row[b] for b in self._want]
        out: list[float] = []
        for r in self._rows:
            out += floats[r : r + _BODY_STRIDE]
        return out
