"""A thin, deterministic pymunk world for the planar problems.

What this layer adds to bare pymunk, and the traps it handles (FIELD-NOTES):

* Friction per *pair* of named parts (:meth:`World.set_mu`, default μ per
  pair). pymunk multiplies the two shapes' coefficients, so before the first
  step each part gets a coefficient whose products are the pairs' μ exactly
  (:mod:`sim2d.world_friction`; an object at 1.0, fingers and table at their
  μ); a pair that is not a product gets a ``pre_solve`` for its two collision
  types only (or a wildcard one if the caller set collision types itself).
* Contact readout without Python collision callbacks (``readout="batched"``,
  the default): after every substep one ``pymunk.batch`` query copies the
  active arbiters (:mod:`sim2d.world_log`). ``readout="callbacks"`` keeps the
  original wildcard ``pre_solve``/``post_solve`` readout as the reference
  (:mod:`sim2d.world_contacts`, which also holds :class:`ContactReading` and
  the conversion of the per-pair sums into readings).
* ``collision_slop`` of 0.1 is enormous at metre scale: default 1e-4 m.
* Contact forces are ``arbiter.total_impulse / dt`` (summed over ≤ 2 points of
  one shape pair), averaged over the substeps of one :meth:`World.step`; each
  finger is its own shape so each gets its own force.
* Kinematic bodies are driven by velocity: :meth:`World.drive_to` sets the
  velocity that reaches a target pose at the end of the step.
* Fixed ``dt`` with substeps; the same inputs give bit-identical results.
* ``collision_persistence = 1``: stale cached contacts would over-report forces.

docs/sim2d-performance.md has the measurements and the readout's exact semantics.
Units SI, planar frame x right, y up, gravity −y, angles CCW (docs/conventions.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pymunk
from numpy.typing import ArrayLike

from sim2d.world_contacts import ContactReading as ContactReading
from sim2d.world_contacts import net_force, post_solve, readings
from sim2d.world_friction import FrictionPlan, plan_friction, touching_pairs
from sim2d.world_log import IS, ArbiterLog, History, SidePart, side_parts, step_pairs
from sim2d.world_native import follow
from twin.errors import TwinInputError
from twin.geometry import GRAVITY, FloatArray, PlanarObject

#: How :class:`World` reads contacts: one ``pymunk.batch`` query per substep
#: (fast, the default) or wildcard Python collision callbacks (the reference).
Readout = Literal["batched", "callbacks"]
READOUTS: tuple[Readout, ...] = ("batched", "callbacks")


class SimError(TwinInputError):
    """A simulation set up with inconsistent or unusable parameters."""


@dataclass(frozen=True)
class SimConfig:
    """Integration settings: ``dt`` (s) per recorded step, split into ``substeps``."""

    dt: float = 1e-3
    substeps: int = 2
    iterations: int = 30
    collision_slop: float = 1e-4
    gravity: float = GRAVITY
    default_mu: float = 0.5

    def __post_init__(self) -> None:
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise SimError(f"dt must be a positive number of seconds, got {self.dt}")
        if self.substeps < 1 or self.iterations < 1:
            raise SimError("substeps and iterations must be >= 1")
        if not (self.collision_slop >= 0 and self.default_mu >= 0):
            raise SimError("collision_slop and default_mu must be >= 0")


def _body(shape: pymunk.Shape) -> pymunk.Body:
    body = shape.body
    if body is None:  # pragma: no cover - World only holds shapes it attached
        raise SimError("a shape of the world has no body")
    return body


class World:
    """A pymunk space with named parts, per-pair friction and contact-force readout.

    ``readout`` (module docstring): ``"batched"`` or ``"callbacks"``; both give
    the same physics and the same forces, the contact geometry of a step may
    differ (docs/sim2d-performance.md).
    """

    def __init__(self, config: SimConfig | None = None, *, readout: Readout = "batched") -> None:
        if readout not in READOUTS:
            raise SimError(f"readout must be one of {', '.join(READOUTS)}, got {readout!r}")
        self.config = config or SimConfig()
        self.readout: Readout = readout
        self.space = pymunk.Space()
        self.space.gravity = (0.0, -self.config.gravity)
        self.space.iterations = self.config.iterations
        self.space.collision_slop = self.config.collision_slop
        # A contact that breaks and re-forms within pymunk's default persistence
        # (3 steps) carries a stale accumulated impulse that is reported by
        # total_impulse but never applied (found by the dynamic-pick twin: P2
        # read 10-40 % high vs the object's momentum change). Persist 1 step.
        self.space.collision_persistence = 1
        self.bodies: dict[str, pymunk.Body] = {}
        self._label: dict[pymunk.Shape, str] = {}
        self._mu: dict[frozenset[str], float] = {}
        # per label pair: [impulse x, y, point x, y, normal x, y, point reads]
        self._acc: dict[tuple[str, str], list[float]] = {}
        self.time = 0.0
        self.steps = 0
        self._substep_hooks: list[Callable[[], None]] = []
        self._last_substep = True
        # batched readout: friction plan, arbiter records, part names per body
        self._dirty = True
        self._plan = FrictionPlan({}, ())
        self._types: dict[str, int] = {}
        self._log = ArbiterLog(self.space)
        self._start = 0  # first record of the last step
        self._last_start = 0  # first record of its last substep
        self._parsed = True
        self._history: History | None = None
        self._names: list[str] = []
        self._single: dict[int, str] = {}
        self._multi: dict[int, list[SidePart]] = {}
        #: collision-handler keys World installed (its callbacks never change the space)
        self._own_handlers: set[object] = set()
        if readout == "callbacks":
            self.space.on_collision(
                None, None, pre_solve=self._pre_solve, post_solve=self._post_solve
            )
            self._own_handlers.add((None, None))

    # ---- building -------------------------------------------------------
    def add_body(
        self,
        name: str,
        body: pymunk.Body,
        shapes: list[pymunk.Shape],
        labels: list[str] | None = None,
    ) -> None:
        if name in self.bodies:
            raise SimError(f"a part named {name!r} already exists")
        if self._history is not None:
            raise SimError("parts cannot be added while a history is recorded")
        for i, s in enumerate(shapes):
            s.friction = 1.0
            s.elasticity = 0.0
            self._label[s] = labels[i] if labels else name
        if body is self.space.static_body:
            self.space.add(*shapes)
        else:
            self.space.add(body, *shapes)
        self.bodies[name] = body
        self._dirty = True

    def add_table(self, *, name: str = "table", y: float = 0.0, half_length: float = 2.0) -> None:
        """A static table: the segment y = ``y`` from −half_length to +half_length."""
        seg = pymunk.Segment(self.space.static_body, (-half_length, y), (half_length, y), 0.0)
        self.add_body(name, self.space.static_body, [seg])

    def add_static_segment(
        self, name: str, a: ArrayLike, b: ArrayLike, *, radius: float = 0.0
    ) -> None:
        """A static segment (a wall, a palm beam, an incline)."""
        seg = pymunk.Segment(
            self.space.static_body, tuple(np.asarray(a, float)), tuple(np.asarray(b, float)), radius
        )
        self.add_body(name, self.space.static_body, [seg])

    def add_object(
        self, obj: PlanarObject, *, name: str = "object", pose: ArrayLike = (0.0, 0.0, 0.0)
    ) -> pymunk.Body:
        """A dynamic convex polygon; ``pose`` = (x, y, θ) of the object frame in the world."""
        body = pymunk.Body(obj.mass, obj.inertia_about(obj.com))
        # pymunk bodies rotate about their centre of gravity: put it at the CoM.
        body.center_of_gravity = tuple(obj.com)
        verts = [tuple(v) for v in obj.polygon.vertices]
        shape = pymunk.Poly(body, verts, radius=0.0)
        x, y, th = (float(v) for v in np.asarray(pose, dtype=np.float64).reshape(3))
        # Setting the angle rotates the body about its centre of gravity, so set
        # it before the position of the object-frame origin.
        body.angle = th
        body.position = (x, y)
        self.add_body(name, body, [shape])
        return body

    def add_kinematic(
        self,
        name: str,
        *,
        circles: ArrayLike = (),
        radius: float = 0.002,
        polys: list[ArrayLike] | None = None,
        pose: ArrayLike = (0.0, 0.0, 0.0),
        part_names: list[str] | None = None,
    ) -> pymunk.Body:
        """A velocity-driven body made of small circles (point fingers) and/or polygons.

        Each circle/polygon is its own shape with its own name (``part_names``,
        default ``name/0``, ``name/1`` …) so contact forces are read per finger.
        """
        body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        x, y, th = (float(v) for v in np.asarray(pose, dtype=np.float64).reshape(3))
        body.position = (x, y)
        body.angle = th
        shapes: list[pymunk.Shape] = []
        pts = np.asarray(circles, dtype=np.float64).reshape(-1, 2)
        for p in pts:
            shapes.append(pymunk.Circle(body, radius, tuple(p)))
        for poly in polys or []:
            shapes.append(pymunk.Poly(body, [tuple(v) for v in np.asarray(poly, float)]))
        labels = part_names or [f"{name}/{i}" for i in range(len(shapes))]
        if len(labels) != len(shapes):
            raise SimError(f"{len(labels)} part names for {len(shapes)} shapes")
        self.add_body(name, body, shapes, labels)
        return body

    def set_mu(self, a: str, b: str, mu: float) -> None:
        """Coulomb friction coefficient between parts named ``a`` and ``b``."""
        if not (math.isfinite(mu) and mu >= 0):
            raise SimError(f"friction coefficient must be a finite number >= 0, got {mu}")
        self._mu[frozenset((a, b))] = float(mu)
        self._dirty = True

    def prepare(self) -> FrictionPlan:
        """Set every part's friction coefficient and the pre_solve handlers it needs.

        Called by :meth:`step` (batched readout) whenever parts or μ changed.
        Pairs that can touch get μ as the product of their shapes' coefficients
        where that is exact (:func:`sim2d.world_friction.plan_friction`); the
        rest get :meth:`_pre_solve` through a handler for their collision types
        (World numbers the parts' collision types itself, unless the caller
        set some, in which case a wildcard handler covers every pair). Also
        maps bodies to part names for the readout. Returns the plan.
        """
        items = list(self._label.items())
        dynamic = {lab for sh, lab in items if _body(sh).body_type == pymunk.Body.DYNAMIC}
        plan = plan_friction(touching_pairs(items), self._pair_mu, dynamic=dynamic)
        for sh, lab in items:
            f = plan.friction.get(lab)
            if f is not None:
                sh.friction = f
        if plan.callback_pairs:
            ours = {t for t in self._types.values()}
            if all(sh.collision_type == 0 or sh.collision_type in ours for sh, _ in items):
                needed = {lab for pair in plan.callback_pairs for lab in pair}
                for sh, lab in items:
                    if lab in needed:
                        sh.collision_type = self._types.setdefault(lab, len(self._types) + 1)
                for la, lb in plan.callback_pairs:
                    ta, tb = self._types[la], self._types[lb]
                    self.space.on_collision(ta, tb, pre_solve=self._pre_solve)
                    self._own_handlers.add((ta, tb))
            else:
                self.space.on_collision(None, None, pre_solve=self._pre_solve)
                self._own_handlers.add((None, None))
        self._names = sorted({lab for _, lab in items})
        index = {lab: i for i, lab in enumerate(self._names)}
        per_body: dict[int, dict[int, list[pymunk.Shape]]] = {}
        for sh, lab in items:
            per_body.setdefault(_body(sh).id, {}).setdefault(index[lab], []).append(sh)
        self._single = {b: self._names[next(iter(d))] for b, d in per_body.items() if len(d) == 1}
        self._multi = {b: side_parts(d) for b, d in per_body.items() if len(d) > 1}
        self._plan = plan
        self._dirty = False
        return plan

    # ---- stepping ------------------------------------------------------
    def _pair_mu(self, la: str, lb: str) -> float:
        mu = self._mu.get(frozenset((la, lb)))
        if mu is None:  # fall back to the body name of a part ("ee/0" → "ee")
            mu = self._mu.get(frozenset((la.split("/")[0], lb.split("/")[0])))
        return self.config.default_mu if mu is None else mu

    def _pre_solve(self, arb: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        sa, sb = arb.shapes
        arb.friction = self._pair_mu(self._label[sa], self._label[sb])

    #: the callback readout's ``post_solve`` (a method: ``self`` is its ``world``)
    _post_solve = post_solve

    def drive_to(self, name: str, pose: ArrayLike) -> None:
        """Set a kinematic body's velocity so it reaches ``pose`` (x, y, θ) after one step."""
        body = self.bodies[name]
        if body.body_type != pymunk.Body.KINEMATIC:
            raise SimError(f"{name!r} is not a kinematic body")
        x, y, th = (float(v) for v in np.asarray(pose, dtype=np.float64).reshape(3))
        dt = self.config.dt
        body.velocity = ((x - body.position.x) / dt, (y - body.position.y) / dt)
        body.angular_velocity = (th - body.angle) / dt

    def set_velocity(self, name: str, v: ArrayLike, omega: float = 0.0) -> None:
        """Set a kinematic body's linear (2,) and angular velocity."""
        body = self.bodies[name]
        body.velocity = tuple(np.asarray(v, dtype=np.float64))
        body.angular_velocity = float(omega)

    def on_substep(self, hook: Callable[[], None]) -> None:
        """Call ``hook`` before every substep (pymunk clears applied forces after each)."""
        self._substep_hooks.append(hook)

    def step(self) -> None:
        """Advance one ``dt`` (in ``substeps`` fixed substeps) and collect contacts."""
        n = self.config.substeps
        h = self.config.dt / n
        hooks = self._substep_hooks
        space = self.space
        if self.readout == "callbacks":
            self._acc = {}
            for i in range(n):
                for hook in hooks:
                    hook()
                self._last_substep = i == n - 1
                space.step(h)
        else:
            if self._dirty:
                self.prepare()
            log, hist = self._log, self._history
            count, read = log.ints_count, log.read
            if hist is None:
                log.clear()
                start = 0
            else:
                start = count() // IS
            if hooks:
                for _ in range(n - 1):
                    for hook in hooks:
                        hook()
                    space.step(h)
                    read()
                for hook in hooks:
                    hook()
            else:
                for _ in range(n - 1):
                    space.step(h)
                    read()
            space.step(h)
            last = count() // IS
            read()
            self._start, self._last_start, self._parsed = start, last, False
            if hist is not None:
                hist.end_step(last, count() // IS)
        self.time = (self.steps + 1) * self.config.dt
        self.steps += 1

    def follow(self, name: str, poses: ArrayLike) -> None:
        """Step once per row of ``poses`` (M, 3), driving kinematic ``name`` to that pose.

        The same as ``for pose in poses: drive_to(name, pose); step()``, bit for
        bit, with the Python of each step cut down to the velocity setters, the
        substeps and the batched reads (:func:`sim2d.world_native.native_stepper`
        calls Chipmunk's step directly when that is safe).
        """
        body = self.bodies[name]
        if body.body_type != pymunk.Body.KINEMATIC:
            raise SimError(f"{name!r} is not a kinematic body")
        arr = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        if self.readout != "batched":
            for pose in arr:
                self.drive_to(name, pose)
                self.step()
            return
        if self._dirty:
            self.prepare()
        follow(self, name, arr)

    def _parse(self) -> None:
        """The last step's arbiter records as ``_acc`` (:func:`sim2d.world_log.step_pairs`)."""
        log, start = self._log, self._start
        ints, floats = log.lists() if start == 0 else (log.ints(start), log.floats(start))
        self._acc = step_pairs(
            ints,
            floats,
            last=self._last_start - start,
            single=self._single,
            multi=self._multi,
            names=self._names,
        )
        self._parsed = True

    # ---- history ---------------------------------------------------------
    def record_history(self) -> None:
        """Keep every following step's contact records and body poses (batched readout).

        Read them at the end with :meth:`contact_history` and :meth:`pose_history`;
        :meth:`contacts` still reads the last step. No parts may be added after.
        """
        if self.readout != "batched":
            raise SimError("a history needs the batched readout")
        if self._dirty:
            self.prepare()
        self._log.clear()
        self._history = History(self.space, self._log)

    def contact_history(self, part: str) -> dict[str, FloatArray]:
        """Per recorded step, the contacts of ``part`` with every other part it touched.

        Returns other part name → (N, 6) rows (px, py, nx, ny, fx, fy) for the
        N steps since :meth:`record_history`: the contact point, the unit normal
        into ``part`` and the force on ``part`` (N), exactly as :meth:`contacts`
        gives them step by step; NaN point/normal and zero force in a step
        without contact.
        """
        hist = self._require_history()
        names = self._names
        if part not in names:
            raise SimError(f"no part named {part!r}; parts are {', '.join(names)}")
        index = {lab: i for i, lab in enumerate(names)}
        ns = self.config.substeps
        rows = hist.pairs(
            index[part],
            single={b: index[lab] for b, lab in self._single.items()},
            multi=self._multi,
            n_labels=len(names),
            dt=self.config.dt / ns * ns,  # as contacts(): h · substeps
        )
        return {names[k]: v for k, v in rows.items()}

    def pose_history(self, name: str) -> FloatArray:
        """(N + 1, 3) poses (x, y, θ) of body ``name``: at :meth:`record_history`, then after
        each step."""
        hist = self._require_history()
        if name not in self.bodies:
            raise SimError(f"no body named {name!r}; bodies are {', '.join(self.bodies)}")
        return hist.poses(self.bodies[name].id)

    def _require_history(self) -> History:
        if self._history is None:
            raise SimError("no history: call record_history() before stepping")
        return self._history

    # ---- readout -------------------------------------------------------
    def contacts(self) -> list[ContactReading]:
        """Contacts during the last step; force on ``a`` from ``b`` (substep mean).

        Point (mean of the ≤ 2 contact points) and normal: those of the last
        substep, or of the first substep the pair touched if it did not touch in
        the last (both readouts alike).
        """
        if not self._parsed:
            self._parse()
        return readings(self._acc, self.config.dt, self.config.substeps)

    def force_on(self, part: str, by: str) -> FloatArray:
        """Total force (2,) on part/body ``part`` from part/body ``by`` in the last step."""
        return net_force(self.contacts(), part, by)

    def pose(self, name: str) -> FloatArray:
        """(x, y, θ) of a body's frame in the world."""
        b = self.bodies[name]
        return np.array([b.position.x, b.position.y, b.angle])

    def velocity(self, name: str) -> FloatArray:
        """(vx, vy, ω) of a body."""
        b = self.bodies[name]
        return np.array([b.velocity.x, b.velocity.y, b.angular_velocity])
