"""The serpentine gripper's mechanism as a pymunk plant (thesis ch. 6, Figs. 6.1-6.3, 6.7).

The rig is simulated in **top view**: the plane is the table, x along the palm
beam β (y = 0), y away from it, angles CCW. Nothing pulls in the plane (no
in-plane gravity); the cylinders stand on the table and slide on it against
Coulomb table friction. See docs/sim2d-serpentine.md for every modelling
decision and where it departs from the thesis.

Mechanism (one :class:`ChainPlant`):

* ``n`` links; link k (1-based) turns about hinge O_k and carries a round pad
  of radius R_G centred on its distal hinge O_{k+1}. A link touching a
  cylinder of radius R_O therefore has O_{k+1} at R_O + R_G from the centre
  with the contact on the radial line (Fig. 6.3), so successive contact
  hinges are a chord d apart and subtend α_i (eq. 6.1.1).
* Self-locking (Fig. 6.2): hinge k ≥ 2 is held straight by a lock (a pymunk
  ``GearJoint``) until link k−1's pad presses with a force whose first-order
  low-pass (the release lever, time constant ``lever_time_s``) exceeds
  ``unlock_force_n``. Hinge 1 is always free.
* The pawl (Fig. 6.2 caption: link i−1 "remains fixed with respect to the
  object"): when link k's pad releases lock k+1, the hinge that was driving
  link k (the nearest free hinge j ≤ k) is fixed at its current angle (a
  stiff rotary spring). So one hinge at a time is free and driven: the chain
  closes one segment after the other, as in Fig. 6.2 (right).
* One tendon over equal pulleys: tension T applies the couple T·r at every
  hinge (generalised force r·T per joint). With r = r_spool the motor angle
  is Σ φ_k (φ_k the closing angle of hinge k) and the motor torque is T·r.
* The motor is a torque-limited PD position servo whose set point advances at
  ``close_rate_rad_s`` while commanded to close and stands still on hold.

Contact forces are read by :class:`sim2d.serpentine_world.BatchedWorld` (one
batched pymunk query per substep, friction from the shapes) or, with
``contact_readout="callbacks"``, by :class:`sim2d.world.World`'s per-contact
callbacks; both give the same readings (docs/sweep.md, "Speed").
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
import pymunk

from sim2d.serpentine_native import ChainNative, chain_native
from sim2d.serpentine_rig import (
    ChainGeometry,
    CylinderSpec,
    LockModel,
    MotorModel,
    SerpentineSimError,
    check_layout,
)
from sim2d.serpentine_world import BatchedWorld, BodyReader
from sim2d.world import SimConfig, World
from sim2d.world_native import body_torque_setter
from twin.geometry import GRAVITY, FloatArray

#: How the plant reads contact forces: one batched query per substep (fast), or
#: World's per-arbiter Python callbacks (the reference; same readings).
ContactReadout = Literal["batched", "callbacks"]
CONTACT_READOUTS: tuple[ContactReadout, ...] = ("batched", "callbacks")
#: Collision types: only pad–palm and object–object pairs need a friction callback.
_OBJECT_TYPE, _PAD_TYPE, _PALM_TYPE = 1, 2, 3


@dataclass(frozen=True)
class PlantState:
    """What the plant reads after one step (the sensors and the ground truth).

    ``hinge_angles`` (n,) closing angles φ_k (rad); ``pad_forces`` (n,) normal
    force on each pad from anything (N, the link force sensor); ``object_forces``
    (n_obj, n) the part of it from each object; ``object_poses`` (n_obj, 3)
    (x, y, θ); ``hinges`` (n + 1, 2) O_1 … O_{n+1}; ``locked`` (n,) whether hinge
    1 … n is held (straight lock or pawl) rather than free.
    """

    t: float
    motor_angle: float
    motor_velocity: float
    motor_torque: float
    hinge_angles: FloatArray
    pad_forces: FloatArray
    object_forces: FloatArray
    object_poses: FloatArray
    hinges: FloatArray
    locked: tuple[bool, ...]


def _callback_world(cfg: SimConfig) -> World:
    """A World reading contacts through its per-arbiter Python callbacks (the reference).

    World grew a ``readout`` option (its own batched readout by default); a World
    without it always reads through the callbacks.
    """
    try:
        return World(cfg, readout="callbacks")  # type: ignore[call-arg, unused-ignore]
    except TypeError:
        return World(cfg)


class RawStep(NamedTuple):
    """One :meth:`ChainPlant.advance` as plain lists (the fast path of the recorder).

    ``bodies``: ``[angle, x, y, ω]`` of links 1 … n then of each object (rad,
    m, rad/s; x, y the body origin: hinge O_k for link k, the centre for an
    object); ``pad_forces`` (n) and ``object_forces`` (n_obj × n) N as in
    :class:`PlantState`; ``motor_torque`` N·m; ``locked`` per hinge.
    """

    t: float
    bodies: list[float]
    pad_forces: list[float]
    object_forces: list[list[float]]
    motor_torque: float
    locked: tuple[bool, ...]


class ChainPlant:
    """Chain, palm and cylinders in one pymunk world; advance with :meth:`step`."""

    def __init__(
        self,
        objects: Sequence[CylinderSpec],
        *,
        geometry: ChainGeometry | None = None,
        motor: MotorModel | None = None,
        lock: LockModel | None = None,
        config: SimConfig | None = None,
        contact_readout: ContactReadout = "batched",
    ) -> None:
        if contact_readout not in CONTACT_READOUTS:
            raise SerpentineSimError(
                f"contact_readout must be one of {', '.join(CONTACT_READOUTS)}, "
                f"got {contact_readout!r}"
            )
        self.geometry = g = geometry if geometry is not None else ChainGeometry()
        self.motor = motor if motor is not None else MotorModel()
        self.lock = lock if lock is not None else LockModel()
        cfg = config if config is not None else SimConfig(dt=1e-3, substeps=2, gravity=0.0)
        if cfg.gravity != 0.0:
            raise SerpentineSimError(
                f"the serpentine rig is simulated in top view: gravity must be 0, got {cfg.gravity}"
            )
        self.objects = tuple(objects)
        check_layout(self.objects, g)
        self.contact_readout = contact_readout
        self.world = w = BatchedWorld(cfg) if contact_readout == "batched" else _callback_world(cfg)
        w.add_static_segment("palm", (g.palm_m[0], 0.0), (g.palm_m[1], 0.0))
        for shape in w.space.static_body.shapes:
            shape.collision_type = _PALM_TYPE
        # hinge O_1's knuckle: a static disc (the chain passes through it), on a static
        # body of its own so that contacts name it apart from the palm
        housing = pymunk.Body(body_type=pymunk.Body.STATIC)
        centre = (float(g.base_m[0]), float(g.base_m[1]))
        base = pymunk.Circle(housing, g.housing_radius_m, centre)
        base.filter = pymunk.ShapeFilter(group=1)
        w.add_body("base", housing, [base])
        self._build_chain()
        self._build_objects()
        if isinstance(w, BatchedWorld):
            # every other pair's μ is the product of its shapes' frictions (object μ × 1)
            w.use_pair_friction(_OBJECT_TYPE, _OBJECT_TYPE)
            w.use_pair_friction(_PAD_TYPE, _PALM_TYPE)
        self._obj_index = {s.name: i for i, s in enumerate(self.objects)}
        #: part name → (link index 0-based or None, object index or None)
        self._part_index: dict[str, tuple[int | None, int | None]] = {
            f"link{k + 1}": (k, None) for k in range(g.n_links)
        }
        self._part_index.update({s.name: (None, i) for i, s in enumerate(self.objects)})
        self._reader = BodyReader(w.space, [*self.links, *(w.bodies[s.name] for s in self.objects)])
        self._locked = tuple(st != "free" for st in self.hinge_state)
        self._set_point = 0.0
        self._set_rate = 0.0
        self._torque = 0.0
        self._close_time = 0.0
        #: low-passed pad forces of the release levers (N), one per link
        self._lever = [0.0] * g.n_links
        lt = self.lock.lever_time_s
        self._lever_gain = 1.0 if lt == 0 else 1.0 - math.exp(-cfg.dt / lt)
        self._pushes: list[tuple[pymunk.Body, tuple[float, float]]] = []
        #: (t s, hinge index 0-based that was unlocked, motor angle rad)
        self.unlock_log: list[tuple[float, int, float]] = []
        self._set_tendon = body_torque_setter(self.links[-1])  # the C call, at every substep
        w.on_substep(self._apply_loads)
        #: the C step (sim2d.serpentine_native), made at the first step; False: Python
        self._native: ChainNative | bool | None = None

    # ---- building ------------------------------------------------------
    def _build_chain(self) -> None:
        g, w = self.geometry, self.world
        space = w.space
        no_self = pymunk.ShapeFilter(group=1)  # pads overlap their neighbours (d < 2 R_G)
        hinges = g.open_hinges()
        self.links: list[pymunk.Body] = []
        #: per hinge 1 … n: "locked" (straight, Fig. 6.2), "free" (driven) or "fixed" (pawl)
        self.hinge_state: list[str] = ["free"] + ["locked"] * (g.n_links - 1)
        self._gears: list[pymunk.Constraint | None] = [None] * g.n_links
        moment = g.link_mass_kg * (g.link_m**2 / 12.0 + g.rg_m**2 / 4.0)
        for k in range(g.n_links):
            body = pymunk.Body(g.link_mass_kg, moment)
            body.center_of_gravity = (g.link_m / 2.0, 0.0)
            body.angle = g.open_angle_rad
            body.position = tuple(hinges[k])
            pad = pymunk.Circle(body, g.rg_m, (g.link_m, 0.0))
            pad.filter = no_self
            pad.collision_type = _PAD_TYPE
            w.add_body(f"link{k + 1}", body, [pad])
            parent = space.static_body if k == 0 else self.links[-1]
            rel0 = body.angle - parent.angle
            space.add(pymunk.PivotJoint(parent, body, tuple(hinges[k])))
            # closing is CW: the relative angle may fall from rel0 by max_closing_rad
            space.add(pymunk.RotaryLimitJoint(parent, body, rel0 - g.max_closing_rad, rel0))
            fric = pymunk.GearJoint(parent, body, rel0, 1.0)
            fric.max_bias, fric.max_force = 0.0, self.motor.hinge_friction_nm
            space.add(fric)
            if k > 0:
                gear = pymunk.GearJoint(parent, body, rel0, 1.0)
                space.add(gear)
                self._gears[k] = gear
            self.links.append(body)

    def _build_objects(self) -> None:
        w = self.world
        for spec in self.objects:
            r, m = float(spec.radius_m), float(spec.mass_kg)
            body = pymunk.Body(m, 0.5 * m * r * r)
            body.position = (float(spec.x_m), r)
            shape = pymunk.Circle(body, r)
            w.add_body(spec.name, body, [shape])
            # μ against pads, palm and housing (friction 1.0 each) is this product, exactly
            shape.friction = float(spec.mu)
            shape.collision_type = _OBJECT_TYPE
            # Table friction (top view): velocity constraints to the static body with
            # no position correction and a force cap, i.e. Coulomb sliding friction
            # μ_t m g on the translation and (2/3) μ_t m g R on the spin (a uniformly
            # loaded disc base).
            f_max = float(spec.mu_table) * m * GRAVITY
            slide = pymunk.PivotJoint(w.space.static_body, body, (0.0, 0.0), (0.0, 0.0))
            slide.max_bias, slide.max_force = 0.0, f_max
            spin = pymunk.GearJoint(w.space.static_body, body, 0.0, 1.0)
            spin.max_bias, spin.max_force = 0.0, 2.0 / 3.0 * f_max * r
            w.space.add(slide, spin)
            w.set_mu(spec.name, "palm", float(spec.mu))
            w.set_mu(spec.name, "base", float(spec.mu))
            for k in range(self.geometry.n_links):
                w.set_mu(spec.name, f"link{k + 1}", float(spec.mu))
            for other in self.objects:
                if other.name != spec.name:
                    w.set_mu(spec.name, other.name, min(float(spec.mu), float(other.mu)))

    # ---- kinematics ----------------------------------------------------
    def hinge_angles(self) -> FloatArray:
        """Closing angle φ_k of hinges 1 … n (rad, ≥ 0, CW from the straight lock pose)."""
        a = np.fromiter((b.angle for b in self.links), dtype=np.float64, count=len(self.links))
        phi = np.empty_like(a)
        phi[0] = self.geometry.open_angle_rad - a[0]
        phi[1:] = a[:-1] - a[1:]
        return phi

    def _motor_velocity(self) -> float:
        # Σ φ̇_k telescopes to −ω_n (the last link's absolute rate)
        return -float(self.links[-1].angular_velocity)

    def motor_angle(self) -> float:
        """Motor angle (rad) = Σ φ_k: with r_pulley = r_spool it telescopes to θ_open − θ_n."""
        return float(self.geometry.open_angle_rad - self.links[-1].angle)

    def hinge_points(self) -> FloatArray:
        """World positions (n + 1, 2) of hinges O_1 … O_{n+1}."""
        d = self.geometry.link_m
        pts = [tuple(self.links[0].position)]
        pts.extend(tuple(b.local_to_world((d, 0.0))) for b in self.links)
        return np.asarray(pts, dtype=np.float64)

    # ---- actuation -----------------------------------------------------
    def push(self, name: str, force_n: tuple[float, float]) -> None:
        """Apply a constant world-frame force (N) at cylinder ``name``'s centre from now on."""
        body = self.world.bodies[name]
        self._pushes = [(b, f) for b, f in self._pushes if b is not body]
        self._pushes.append((body, (float(force_n[0]), float(force_n[1]))))
        if isinstance(self._native, ChainNative):
            self._native.set_pushes()

    def _apply_loads(self) -> None:
        for body, f in self._pushes:  # pymunk clears applied forces after every substep
            body.apply_force_at_world_point(f, body.position)
        # The tendon: the couple T·r = τ at every hinge, CW on the distal link and CCW
        # on the proximal one (generalised force τ per joint, any lock state). Summed
        # per body, every link but the last gets −τ + τ = 0 (exactly, in floating
        # point) and the base takes +τ, so only the last link's torque is set.
        self._set_tendon(-self._torque)

    def _servo(self, close: bool) -> None:
        m, dt = self.motor, self.world.config.dt
        angle = self.motor_angle()
        if close:
            self._close_time += dt
            ramp = 1.0 if m.start_ramp_s == 0 else min(1.0, self._close_time / m.start_ramp_s)
            rate = m.close_rate_rad_s * ramp
            ahead = angle + m.torque_limit_nm / m.kp_nm_per_rad
            self._set_point = min(self._set_point + rate * dt, ahead)
            self._set_rate = rate
        else:
            self._set_rate = 0.0
        err = self._set_point - angle
        derr = self._set_rate - self._motor_velocity()
        tau = m.kp_nm_per_rad * err + m.kd_nms_per_rad * derr
        self._torque = min(max(tau, 0.0), m.torque_limit_nm)

    # ---- stepping ------------------------------------------------------
    def _forces(self) -> tuple[list[float], list[list[float]]]:
        n = self.geometry.n_links
        if isinstance(self.world, BatchedWorld):
            return self._batched_forces(self.world)
        pads = [0.0] * n
        per_obj = [[0.0] * n for _ in self.objects]
        idx = self._obj_index
        for c in self.world.contacts():
            # force on a · normal into a = force on b · normal into b: the push
            fn = max(0.0, float(c.force @ c.normal))
            for own, other in ((c.a, c.b), (c.b, c.a)):
                if own.startswith("link"):
                    k = int(own[4:]) - 1
                    pads[k] += fn
                    j = idx.get(other)
                    if j is not None:
                        per_obj[j][k] += fn
        return pads, per_obj

    def _batched_forces(self, world: BatchedWorld) -> tuple[list[float], list[list[float]]]:
        """:meth:`_forces` from the batched pair sums (the same formula as World.contacts)."""
        n = self.geometry.n_links
        pads = [0.0] * n
        per_obj = [[0.0] * n for _ in self.objects]
        cfg = world.config
        hns = cfg.dt / cfg.substeps * cfg.substeps
        part = self._part_index
        none = (None, None)
        for (la, lb), s in sorted(world.pair_sums().items()):
            if not s[4]:
                continue
            ka, ja = part.get(la, none)
            kb, jb = part.get(lb, none)
            if ka is None and kb is None:
                continue
            # force on a (impulse / time) · unit normal into a (−pymunk's a → b normal)
            norm = max(math.hypot(s[2], s[3]), 1e-300)
            fn = max(0.0, -(s[0] / hns * s[2] + s[1] / hns * s[3]) / norm)
            if ka is not None:
                pads[ka] += fn
                if jb is not None:
                    per_obj[jb][ka] += fn
            if kb is not None:
                pads[kb] += fn
                if ja is not None:
                    per_obj[ja][kb] += fn
        return pads, per_obj

    def record_bodies(self, capacity: int = 4096) -> Callable[[], FloatArray] | None:
        """Have the C step (:mod:`sim2d.serpentine_native`) also keep every step's
        ``RawStep.bodies`` in an array from now on; returns the function that reads it
        (steps × 4·bodies), or ``None`` when the plant steps in Python (keep the lists)."""
        native = self._native
        if native is None:
            native = self._native = chain_native(self) or False
        if not native:
            return None
        native.record_bodies(capacity)  # type: ignore[union-attr]
        return native.body_rows  # type: ignore[union-attr]

    @property
    def set_point(self) -> float:
        """The servo's motor-angle set point (rad)."""
        return self._set_point

    def step(self, close: bool) -> PlantState:
        """Set the motor torque for ``close`` (else hold), advance one dt, read the sensors."""
        return self.state_from(self.advance(close))

    def advance(self, close: bool) -> RawStep:
        """:meth:`step` without building the :class:`PlantState` (see :class:`RawStep`).

        In C when it can (:mod:`sim2d.serpentine_native`; the same result, bit for bit).
        """
        native = self._native
        if native is None:
            native = self._native = chain_native(self) or False
        if native:
            return native.advance(close)  # type: ignore[union-attr]
        self._servo(close)
        w = self.world
        w.step()
        pads, per_obj = self._forces()
        self._release_locks(pads)
        return RawStep(w.time, self._reader.read(), pads, per_obj, self._torque, self._locked)

    def hinges_from(self, bodies: list[float]) -> list[tuple[float, float]]:
        """Hinges O_1 … O_{n+1} (m) from :attr:`RawStep.bodies`: O_{k+1} = O_k + d (cos, sin)."""
        d = self.geometry.link_m
        s = bodies
        hinges = [(s[1], s[2])]
        for k in range(self.geometry.n_links):
            a = s[4 * k]
            hinges.append((s[4 * k + 1] + d * math.cos(a), s[4 * k + 2] + d * math.sin(a)))
        return hinges

    def state_from(self, raw: RawStep) -> PlantState:
        """The :class:`PlantState` of one :meth:`advance`."""
        n, s = self.geometry.n_links, raw.bodies
        angles = s[0 : 4 * n : 4]
        phi = [self.geometry.open_angle_rad - angles[0]]
        phi += [angles[k - 1] - angles[k] for k in range(1, n)]
        poses = [s[r + 1 : r + 3] + s[r : r + 1] for r in range(4 * n, len(s), 4)]
        return PlantState(
            t=raw.t,
            motor_angle=self.geometry.open_angle_rad - angles[-1],
            motor_velocity=-s[4 * n - 1],
            motor_torque=raw.motor_torque,
            hinge_angles=np.array(phi),
            pad_forces=np.array(raw.pad_forces),
            object_forces=np.array(raw.object_forces).reshape(len(self.objects), n),
            object_poses=np.array(poses).reshape(len(self.objects), 3),
            hinges=np.array(self.hinges_from(s)),
            locked=raw.locked,
        )

    def _release_locks(self, pads: list[float]) -> None:
        a, lever = self._lever_gain, self._lever
        for k, f in enumerate(pads):
            lever[k] += a * (f - lever[k])
        self._open_locks()

    def _open_locks(self) -> None:
        """Open every lock whose lever has reached the release force (Fig. 6.2)."""
        lk, lever = self.lock, self._lever
        state = self.hinge_state
        for k in range(1, self.geometry.n_links):  # pad of link k (0-based k-1) → hinge k
            if state[k] != "locked" or lever[k - 1] < lk.unlock_force_n:
                continue
            drivers = [j for j in range(k) if state[j] == "free"]
            if drivers:  # else link k−1 is already held by a pawl (it was pushed back on)
                self._fix(drivers[-1])
            gear = self._gears[k]
            if gear is not None:
                self.world.space.remove(gear)
                self._gears[k] = None
            state[k] = "free"
            self._locked = tuple(st != "free" for st in state)
            self.unlock_log.append((self.world.time, k, self.motor_angle()))

    def _fix(self, j: int) -> None:
        """Engage the pawl of hinge j (0-based): hold its current angle."""
        space = self.world.space
        parent = space.static_body if j == 0 else self.links[j - 1]
        body = self.links[j]
        lk = self.lock
        # pymunk's rotary spring measures a.angle − b.angle (the opposite of the joints)
        pawl = pymunk.DampedRotarySpring(
            parent,
            body,
            parent.angle - body.angle,
            lk.pawl_stiffness_nm_per_rad,
            lk.pawl_damping_nms,
        )
        space.add(pawl)
        self._gears[j] = pawl
        self.hinge_state[j] = "fixed"
        self._locked = tuple(st != "free" for st in self.hinge_state)
