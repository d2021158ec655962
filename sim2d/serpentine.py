"""Simulated autonomous grasps with the serpentine gripper (thesis ch. 6, Figs. 6.8-6.11).

:func:`simulate_grasp` puts the Fig. 6.9 controller
(:class:`twin.serpentine_fsm.SerpentineGraspController`) in the loop with the
pymunk plant of :mod:`sim2d.serpentine_chain`: every step (dt = 1 ms) the plant
yields ``(t, motor angle, motor torque, link forces)``, the controller answers
"close" or "hold", and the run records a :class:`twin.trial.Trajectory` with the
same signal names as planned and measured trials (``m1.angle``, ``m1.torque``,
``link<k>.angle``, ``link<k>.force``, ``<object>.x`` …), the controller's
events, the first contact of every link and the radius estimated from the
simulated Δφ (eq. 6.1.5). docs/sim2d-serpentine.md explains the model.

Top view, SI units: x along the palm, y away from it, angles CCW.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np

from sim2d.serpentine_chain import ChainPlant as ChainPlant
from sim2d.serpentine_chain import ContactReadout as ContactReadout
from sim2d.serpentine_chain import PlantState as PlantState
from sim2d.serpentine_chain import RawStep as RawStep
from sim2d.serpentine_rig import ChainGeometry as ChainGeometry
from sim2d.serpentine_rig import CylinderSpec as CylinderSpec
from sim2d.serpentine_rig import LockModel as LockModel
from sim2d.serpentine_rig import MotorModel as MotorModel
from sim2d.serpentine_rig import SerpentineSimError as SerpentineSimError
from sim2d.world import SimConfig
from twin.fsm import Event
from twin.geometry import FloatArray
from twin.serpentine import MIN_CONTACTS, RadiusEstimate, grasp_design, radius_from_dphi
from twin.serpentine import estimate_radius as thesis_estimate_radius
from twin.serpentine_fsm import SerpentineGraspController, TendonCommand, thesis_guards
from twin.trial import Trajectory

Outcome = Literal["held", "slipped", "dropped"]
#: Worst first: the outcome of a multi-object grasp is its objects' worst.
OUTCOMES: tuple[Outcome, ...] = ("dropped", "slipped", "held")
#: Torque (N·m) the S0 guard of the multi-object default controller holds for, and how long.
MULTI_STALL_S = 0.3


class GraspController(Protocol):
    """What :func:`simulate_grasp` needs of a controller (the Fig. 6.9 machine fits)."""

    def step(
        self,
        t: float,
        motor_angle: float,
        motor_torque: float,
        link_forces: Sequence[float] | None = None,
    ) -> tuple[TendonCommand, Event | None]: ...


@dataclass(frozen=True)
class LinkContact:
    """First time link ``link`` (1-based) pressed ``object`` with ≥ the contact force.

    ``hinge`` (2,) its distal hinge O_{k+1} and ``centre`` (2,) the object's
    centre at that instant (m, world); ``motor_angle`` (rad).
    """

    link: int
    object: str
    t: float
    motor_angle: float
    hinge: tuple[float, float]
    centre: tuple[float, float]

    @property
    def hinge_distance_m(self) -> float:
        """|O_{k+1} − centre| at contact: R_O + R_G in the Fig. 6.3 geometry."""
        return math.hypot(self.hinge[0] - self.centre[0], self.hinge[1] - self.centre[1])

    @property
    def polar_angle(self) -> float:
        """Direction (rad, CCW from +x) of O_{k+1} seen from the object's centre."""
        return math.atan2(self.hinge[1] - self.centre[1], self.hinge[0] - self.centre[0])


@dataclass(frozen=True)
class Unlock:
    """Lock of hinge ``hinge`` (1-based) released at ``t`` (s), motor angle (rad)."""

    t: float
    hinge: int
    motor_angle: float


@dataclass(frozen=True)
class ObjectOutcome:
    """How one cylinder ended up (see :func:`simulate_grasp` for the definitions).

    ``holding_links``: links (1-based) whose pad is within the contact gap of it
    at the end; ``moved_m``: its centre's travel over the hold window; ``n_f``:
    links eqs. 6.1.1-6.1.4 (with the palm) require.
    """

    name: str
    outcome: Outcome
    holding_links: tuple[int, ...]
    moved_m: float
    n_f: int


@dataclass(frozen=True)
class ChainResult:
    """One simulated grasp. ``final_hinges`` (n + 1, 2): O_1 … O_{n+1} at the end (m)."""

    trajectory: Trajectory
    events: tuple[Event, ...]
    outcome: Outcome
    objects: tuple[ObjectOutcome, ...]
    contacts: tuple[LinkContact, ...]
    unlocks: tuple[Unlock, ...]
    halted: bool
    t_halt: float | None
    final_state: str
    final_hinges: FloatArray
    final_poses: FloatArray
    geometry: ChainGeometry
    specs: tuple[CylinderSpec, ...]
    #: Wall-clock seconds the run took (not part of equality: runs are deterministic).
    wall_s: float = field(default=0.0, compare=False)

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.trajectory.duration_s / self.wall_s if self.wall_s > 0 else math.inf

    def object_contacts(self, name: str | None = None) -> tuple[LinkContact, ...]:
        """First contacts on one object (default: the only one), in time order."""
        nm = self._name(name)
        return tuple(c for c in self.contacts if c.object == nm)

    def closing_sequence(self, name: str | None = None) -> tuple[LinkContact, ...]:
        """The contacts of the closing sequence on an object: the first contacting link
        and the successive links after it that closed on the object in order."""
        cs = sorted(self.object_contacts(name), key=lambda c: c.t)
        if not cs:
            return ()
        seq = [cs[0]]
        by_link = {c.link: c for c in cs}
        while seq[-1].link + 1 in by_link and by_link[seq[-1].link + 1].t > seq[-1].t:
            seq.append(by_link[seq[-1].link + 1])
        return tuple(seq)

    def radius_estimate(
        self, name: str | None = None, *, skip_first: bool = True
    ) -> RadiusEstimate:
        """R_O by eq. 6.1.5 from the motor-angle differences Δφ between successive contacts.

        The first difference measures the turn of a link about a hinge that is
        not on the object's circle (it is α_i only by chance), so by default it
        is left out: three contacts give one usable Δφ, which is why the thesis
        needs at least three (§6.1). ``skip_first=False`` averages every
        difference, as :func:`twin.serpentine.estimate_radius` does.
        """
        seq = self.closing_sequence(name)
        angles = [c.motor_angle for c in seq]
        design = self.geometry.design
        if not skip_first:
            return thesis_estimate_radius(angles, rg_m=design.rg_m, link_m=design.link_m)
        if len(angles) < MIN_CONTACTS:
            raise SerpentineSimError(
                f"radius estimation needs at least {MIN_CONTACTS} successive link contacts "
                f"on {self._name(name)!r}, got {len(angles)}"
            )
        dphis = tuple(float(b - a) for a, b in itertools.pairwise(angles[1:]))
        mean = sum(dphis) / len(dphis)
        return RadiusEstimate(
            radius_m=radius_from_dphi(mean, rg_m=design.rg_m, link_m=design.link_m),
            mean_dphi=mean,
            dphis=dphis,
            n_contacts=len(angles),
        )

    def outcome_of(self, name: str | None = None) -> ObjectOutcome:
        """The :class:`ObjectOutcome` of one cylinder."""
        nm = self._name(name)
        return next(o for o in self.objects if o.name == nm)

    def _name(self, name: str | None) -> str:
        names = [s.name for s in self.specs]
        if name is None:
            if len(names) != 1:
                raise SerpentineSimError(f"name the object: this grasp has {names}")
            return names[0]
        if name not in names:
            raise SerpentineSimError(f"no object {name!r} in this grasp; it has {names}")
        return name


def default_controller(
    objects: Sequence[CylinderSpec], geometry: ChainGeometry
) -> SerpentineGraspController:
    """The controller :func:`simulate_grasp` uses when given none.

    One cylinder: ``SerpentineGraspController.for_object(R, μ, palm=True)``
    (Fig. 6.9 with n_f from eqs. 6.1.1-6.1.4). Several: the same machine with
    n_f = n (never reached) so the grasp ends by the stall guard S0 once the
    torque has held the 0.35 N·m limit for 0.3 s — §6.2.4: "each grasp
    terminated when the end-effector reached its peak torque".
    """
    if len(objects) == 1:
        s = objects[0]
        return SerpentineGraspController.for_object(
            float(s.radius_m), float(s.mu), palm=True, design=geometry.design
        )
    guards = thesis_guards(float(geometry.n_links), stall_s=MULTI_STALL_S)
    return SerpentineGraspController(guards)


def simulate_grasp(
    objects: Sequence[CylinderSpec],
    *,
    geometry: ChainGeometry | None = None,
    motor: MotorModel | None = None,
    lock: LockModel | None = None,
    controller: GraspController | None = None,
    duration_s: float = 10.0,
    hold_s: float = 0.5,
    dt: float = 1e-3,
    substeps: int = 2,
    contact_force_n: float = 0.2,
    contact_gap_m: float = 1e-3,
    held_motion_m: float = 2e-3,
    disturbance_n: tuple[float, float] = (0.0, 0.0),
    torque_noise_nm: float = 0.0,
    force_noise_n: float = 0.0,
    seed: int = 0,
    contact_readout: ContactReadout = "batched",
) -> ChainResult:
    """Close the chain on ``objects`` under ``controller`` and report the grasp.

    The run ends ``hold_s`` after the controller first commands "hold" (the
    halt), or at ``duration_s``. From the halt on, ``disturbance_n`` (N, world
    frame) pushes every cylinder's centre. Sensed torque and link forces get
    Gaussian noise of the given standard deviations (``seed`` fixes it; the
    same inputs give bit-identical results). Outcomes, per cylinder, at the end:

    * ``held``: it moved less than ``held_motion_m`` over the hold window and
      at least n_f links (eqs. 6.1.1-6.1.4, palm) touch it (pad within
      ``contact_gap_m``), and the controller halted;
    * ``dropped``: no link touches it;
    * ``slipped``: otherwise (touched, but moved, too few links, or no halt).

    ``contact_readout`` picks how the plant reads contact forces
    (:class:`sim2d.serpentine_chain.ChainPlant`): ``"batched"`` (fast) or
    ``"callbacks"`` (the World's per-contact callbacks, the reference).
    """
    geom = geometry if geometry is not None else ChainGeometry()
    specs = tuple(objects)
    for name, v in (("duration_s", duration_s), ("dt", dt)):
        if not (math.isfinite(v) and v > 0):
            raise SerpentineSimError(f"{name} must be a finite number > 0 s, got {v}")
    for name, v in (
        ("hold_s", hold_s),
        ("contact_force_n", contact_force_n),
        ("contact_gap_m", contact_gap_m),
        ("held_motion_m", held_motion_m),
        ("torque_noise_nm", torque_noise_nm),
        ("force_noise_n", force_noise_n),
    ):
        if not (math.isfinite(v) and v >= 0):
            raise SerpentineSimError(f"{name} must be a finite number >= 0, got {v}")
    push = (float(disturbance_n[0]), float(disturbance_n[1]))
    if not all(math.isfinite(v) for v in push):
        raise SerpentineSimError(f"disturbance_n must be finite, got {disturbance_n}")
    plant = ChainPlant(
        specs,
        geometry=geom,
        motor=motor,
        lock=lock,
        config=SimConfig(dt=dt, substeps=substeps, gravity=0.0),
        contact_readout=contact_readout,
    )
    ctrl: GraspController = (
        controller if controller is not None else default_controller(specs, geom)
    )
    rng = np.random.default_rng(seed)
    n_steps = max(1, round(duration_s / dt))
    n = geom.n_links
    rec = _Recorder(geom, [s.name for s in specs], plant.record_bodies(n_steps + 1))
    contacts: list[LinkContact] = []
    untouched = [[True] * n for _ in specs]  # (object, link) pairs not pressed yet
    events: list[Event] = []
    t_halt: float | None = None
    halt_poses: FloatArray | None = None
    close = True
    wall0 = time.perf_counter()
    for _ in range(n_steps):
        raw = plant.advance(close)
        t = raw.t
        tau = raw.motor_torque + (rng.normal(0.0, torque_noise_nm) if torque_noise_nm else 0.0)
        forces = raw.pad_forces
        if force_noise_n:
            noisy = np.asarray(forces) + rng.normal(0.0, force_noise_n, n)
            forces = np.maximum(0.0, noisy).tolist()
        rec.add(raw, tau, forces, plant._set_point)
        for j, row in enumerate(raw.object_forces):  # first presses, by object then link
            if max(row) < contact_force_n:
                continue
            for k, f in enumerate(row):
                if f >= contact_force_n and untouched[j][k]:
                    untouched[j][k] = False
                    contacts.append(_contact(plant, raw, j, k, specs[j].name))
        motor_angle = geom.open_angle_rad - raw.bodies[4 * (n - 1)]
        command, event = ctrl.step(t, motor_angle, tau, forces)
        if event is not None:
            events.append(event)
        close = command.action == "close"
        if not close and t_halt is None:
            t_halt = t
            halt_poses = _centres(raw, n)
            if push != (0.0, 0.0):
                for sp in specs:
                    plant.push(sp.name, push)
        if t_halt is not None and t >= t_halt + hold_s - 1e-12:
            break
    wall = time.perf_counter() - wall0
    traj = rec.build(events)
    st = plant.state_from(raw)
    if halt_poses is None:  # never halted: judge over the last hold window
        i0 = max(0, len(rec.t) - 1 - round(hold_s / dt))
        halt_poses = np.array(rec.body_row(i0)[4 * n :]).reshape(len(specs), 4)[:, 1:3]
    outcomes = tuple(
        _judge(spec, j, st, halt_poses[j], t_halt is not None, geom, contact_gap_m, held_motion_m)
        for j, spec in enumerate(specs)
    )
    worst = min(outcomes, key=lambda o: OUTCOMES.index(o.outcome)).outcome
    state = getattr(ctrl, "state", "halt" if t_halt is not None else "close")
    return ChainResult(
        trajectory=traj,
        events=tuple(events),
        outcome=worst,
        objects=outcomes,
        contacts=tuple(contacts),
        unlocks=tuple(Unlock(t, k + 1, a) for t, k, a in plant.unlock_log),
        halted=t_halt is not None,
        t_halt=t_halt,
        final_state=str(state),
        final_hinges=st.hinges.copy(),
        final_poses=st.object_poses.copy(),
        geometry=geom,
        specs=specs,
        wall_s=wall,
    )


def _contact(plant: ChainPlant, raw: RawStep, j: int, k: int, name: str) -> LinkContact:
    n = plant.geometry.n_links
    h = plant.hinges_from(raw.bodies)[k + 1]
    r = 4 * (n + j)
    return LinkContact(
        link=k + 1,
        object=name,
        t=raw.t,
        motor_angle=plant.geometry.open_angle_rad - raw.bodies[4 * (n - 1)],
        hinge=h,
        centre=(raw.bodies[r + 1], raw.bodies[r + 2]),
    )


def _centres(raw: RawStep, n_links: int) -> FloatArray:
    """Object centres (n_obj, 2) of one raw step, m."""
    return np.array(raw.bodies[4 * n_links :]).reshape(-1, 4)[:, 1:3].copy()


def _judge(
    spec: CylinderSpec,
    j: int,
    st: PlantState,
    start_xy: FloatArray,
    halted: bool,
    geom: ChainGeometry,
    gap_m: float,
    motion_m: float,
) -> ObjectOutcome:
    centre = st.object_poses[j, :2]
    dist = np.linalg.norm(st.hinges[1:] - centre, axis=1) - (float(spec.radius_m) + geom.rg_m)
    holding = tuple(int(k) + 1 for k in np.flatnonzero(dist <= gap_m))
    moved = float(np.linalg.norm(centre - np.asarray(start_xy[:2], dtype=np.float64)))
    n_f = grasp_design(float(spec.radius_m), float(spec.mu), palm=True, design=geom.design).n_f
    outcome: Outcome
    if not holding:
        outcome = "dropped"
    elif halted and moved < motion_m and len(holding) >= n_f:
        outcome = "held"
    else:
        outcome = "slipped"
    return ObjectOutcome(spec.name, outcome, holding, moved, n_f)


class _Recorder:
    """Columnar recorder: keeps each step's raw lists, turns them into arrays at the end."""

    def __init__(
        self,
        geometry: ChainGeometry,
        names: list[str],
        body_rows: Callable[[], FloatArray] | None = None,
    ) -> None:
        self.geometry = geometry
        self.names = names
        #: the plant's own recording of the body rows (its C step writes them), if any
        self._body_rows = body_rows
        self.t: list[float] = []
        #: per step: [angle, x, y, ω] of links 1 … n and of each object (RawStep.bodies)
        self.bodies: list[list[float]] = []
        #: per step: sensed torque (N·m), sensed link forces (n) N, set point (rad), locks
        self.torques: list[float] = []
        self.forces: list[list[float]] = []
        self.set_points: list[float] = []
        self.locked: list[tuple[bool, ...]] = []

    def add(self, raw: RawStep, tau: float, forces: list[float], set_point: float) -> None:
        self.t.append(raw.t)
        if self._body_rows is None:
            self.bodies.append(raw.bodies)
        self.torques.append(tau)
        self.forces.append(forces)
        self.set_points.append(set_point)
        self.locked.append(raw.locked)

    def body_row(self, i: int) -> list[float]:
        """``RawStep.bodies`` of recorded step ``i``."""
        if self._body_rows is not None:
            return self._body_rows()[i].tolist()  # type: ignore[no-any-return]
        return self.bodies[i]

    def build(self, events: list[Event]) -> Trajectory:
        g = self.geometry
        n, rows = g.n_links, len(self.t)
        width = 4 * (n + len(self.names))
        if self._body_rows is not None:
            s = self._body_rows()
            if s.shape != (rows, width):  # pragma: no cover - a plant stepped elsewhere too
                raise SerpentineSimError(f"body rows {s.shape} for {rows} recorded steps")
        else:
            flat = itertools.chain.from_iterable(self.bodies)  # faster than np.array(lists)
            s = np.fromiter(flat, dtype=np.float64, count=rows * width).reshape(rows, width)
        angles = s[:, 0 : 4 * n : 4]
        phi = np.empty_like(angles)
        phi[:, 0] = g.open_angle_rad - angles[:, 0]
        phi[:, 1:] = angles[:, :-1] - angles[:, 1:]
        # hinges O_1 … O_{n+1} as ChainPlant.hinges_from: O_1 is link 1's origin, O_{k+1}
        # link k's origin + d (cos, sin) of its angle
        hx = np.empty((rows, n + 1))
        hy = np.empty((rows, n + 1))
        hx[:, 0], hy[:, 0] = s[:, 1], s[:, 2]
        hx[:, 1:] = s[:, 1 : 4 * n : 4] + g.link_m * np.cos(angles)
        hy[:, 1:] = s[:, 2 : 4 * n : 4] + g.link_m * np.sin(angles)
        theta = np.arctan2(hy[:, 1:] - hy[:, :-1], hx[:, 1:] - hx[:, :-1])
        chain = itertools.chain.from_iterable
        forces = np.fromiter(chain(self.forces), dtype=np.float64, count=rows * n).reshape(rows, n)
        locked = np.fromiter(chain(self.locked), dtype=np.float64, count=rows * n).reshape(rows, n)
        signals: dict[str, FloatArray] = {
            "m1.angle": g.open_angle_rad - angles[:, -1],
            "m1.velocity": -s[:, 4 * n - 1],
            "m1.torque": np.array(self.torques, dtype=np.float64),
            "m1.angle_setpoint": np.array(self.set_points, dtype=np.float64),
        }
        for k in range(n):
            p = f"link{k + 1}."
            signals[p + "angle"] = phi[:, k].copy()
            signals[p + "force"] = forces[:, k].copy()
            signals[p + "locked"] = locked[:, k].copy()
            signals[p + "x"] = hx[:, k].copy()
            signals[p + "y"] = hy[:, k].copy()
            signals[p + "theta"] = theta[:, k].copy()
        for j, nm in enumerate(self.names):
            r = 4 * (n + j)
            for c, q in ((1, "x"), (2, "y"), (0, "theta")):
                signals[f"{nm}.{q}"] = s[:, r + c].copy()
        return Trajectory(
            t=np.array(self.t, dtype=np.float64), signals=signals, source="simulated",
            events=tuple(events),
        )  # fmt: skip
