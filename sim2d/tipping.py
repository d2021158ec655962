"""Tipping pick and place in the pymunk twin (thesis §4.1-4.2, issue 4 part 1).

The plant is :class:`sim2d.arm_plant.ArmPlant` placed by
:func:`sim2d.tipping_scene.pick_scene`; two ways to drive it:

* ``closed-loop`` — the pick (Fig. 4.8) or place (Fig. 4.11) state machine of
  :mod:`twin.pick_fsm` reads the simulated motor angles and torques (``τ =
  −Jᵀ f`` from the finger contact forces, filtered, with seeded noise and bias)
  every ``TorqueSensing.sample_period_s`` (10 ms: a controller polling its
  motors) and its velocity commands turn the motors until the next reading;
* ``open-loop`` — the motors follow the plan: at each plan step the finger
  centres are placed where the plan puts the contacts and the motor angles come
  from the arm's inverse kinematics (projected on the arm's reach), played at
  the thesis' rates.

Every physics step (``SimConfig.dt``, 1 ms; one substep by default,
:data:`SIM_CONFIG`) is recorded into a ``simulated``
:class:`twin.trial.Trajectory` with the signal names of the planned and
measured sources (docs/sim2d-tipping.md lists them). Same inputs and seed →
bit-identical arrays.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from sim2d.arm_advance import advance
from sim2d.arm_native import RowBuffer, native_arm
from sim2d.arm_plant import (
    CONTACT_ENTITIES,
    ArmModel,
    ArmPlant,
    Layout,
    Readout,
    TippingSimError,
    TorqueSensing,
    check_positive,
)
from sim2d.results import TrajectoryResult
from sim2d.tipping_replay import Schedule, open_loop_schedule, plan_error
from sim2d.tipping_scene import (
    GuardLevels,
    PickScene,
    guard_levels,
    near_angle,
    sim_pick_config,
    sim_place_config,
)
from sim2d.world import SimConfig
from twin.fsm import Event
from twin.geometry import FloatArray, rot2
from twin.pick_fsm import (
    ArmCommand,
    ArmSample,
    PickConfig,
    PickMachine,
    PlaceConfig,
    PlaceMachine,
)
from twin.trial import Trajectory

Mode = Literal["open-loop", "closed-loop"]
Task = Literal["pick", "place"]
MODES: tuple[Mode, ...] = ("closed-loop", "open-loop")

#: Relative motion (largest vertex displacement in the end-effector frame over
#: the final hold) above which a lifted object "slipped", m.
SLIP_THRESHOLD_M = 0.003
#: A placed object is upright when |θ| is below this, rad.
UPRIGHT_TOL_RAD = 0.05
#: Hold after the machine is done (or the schedule ends) before classifying, s.
HOLD_S = 0.5
#: A run stops (dropped) if the object falls this far below the table, m.
FELL_OFF_M = 0.5


@dataclass(frozen=True)
class TippingResult(TrajectoryResult):
    """A simulated pick or place and its outcome.

    ``outcome``: pick ``held`` (off the table, touching a finger, moving less
    than ``SLIP_THRESHOLD_M`` relative to the end-effector over the final hold),
    ``slipped`` (off the table and touching a finger but moving more) or
    ``dropped`` (touching the table or no finger at the end); place ``placed``
    (upright on the table), ``slipped`` (upright but more than
    ``SLIP_THRESHOLD_M`` from the planned spot) or ``dropped``.
    ``final_state`` the machine's state (``"schedule"`` in open loop).
    ``plan_error`` (open loop): ``{"max_position_m", "max_theta_rad",
    "final_position_m", "final_theta_rad"}`` of the object against the plan at
    each plan step's time, plus ``ik_residual_m``. ``wall_time_s`` is host time
    (not deterministic).
    """

    task: Task
    mode: Mode
    outcome: str
    trajectory: Trajectory
    final_state: str
    seed: int
    sensing: TorqueSensing
    levels: GuardLevels
    max_load_torque_nm: tuple[float, float]
    torque_limit_nm: float
    relative_motion_m: float
    plan_error: dict[str, float] = field(default_factory=dict)
    wall_time_s: float = 0.0
    arm: ArmModel = "servo"

    @property
    def torque_limit_exceeded(self) -> bool:
        """Whether a motor needed more than its torque limit at some step."""
        return max(self.max_load_torque_nm) > self.torque_limit_nm

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the ``twin sim pick|place --json`` object)."""
        lv = self.levels
        return {
            "task": self.task,
            "mode": self.mode,
            "outcome": self.outcome,
            "placed": self.task == "place" and self.outcome == "held",
            "final_state": self.final_state,
            "duration_s": self.duration_s,
            "final_object_pose": [float(v) for v in self.final_object_pose],
            "events": [e.to_dict() for e in self.events],
            "seed": self.seed,
            "torque_noise": self.sensing.noise_fraction,
            "torque_bias": self.sensing.bias_fraction,
            "torque_filter_s": self.sensing.filter_time_s,
            "torque_sample_period_s": self.sensing.sample_period_s,
            "relative_motion_m": self.relative_motion_m,
            "max_load_torque_nm": list(self.max_load_torque_nm),
            "torque_limit_nm": self.torque_limit_nm,
            "torque_limit_exceeded": self.torque_limit_exceeded,
            "guard_levels_nm": {
                "contact": lv.contact_nm,
                "balance": lv.balance_nm,
                "lift": lv.lift_nm,
                "drop": lv.drop_nm,
            },
            "plan_error": dict(self.plan_error),
            "steps": len(self.trajectory),
            "wall_time_s": self.wall_time_s,
            "real_time_factor": self.real_time_factor,
            "arm": self.arm,
        }


# --------------------------------------------------------------------------- recording

_FRAME_Q = ("x", "y", "theta")
_CONTACT_Q = ("px", "py", "nx", "ny", "fx", "fy")


def signal_names() -> list[str]:
    """The recorded signals, in column order (docs/sim2d-tipping.md)."""
    names = [f"{e}.{q}" for e in ("object", "ee", "finger1", "finger2") for q in _FRAME_Q]
    names += [f"{c}.{q}" for c in CONTACT_ENTITIES for q in _CONTACT_Q]
    names += [f"{m}.{q}" for m in ("m1", "m2") for q in ("angle", "velocity", "torque_load")]
    return names


class _Recorder:
    """The rows (:meth:`ArmPlant.state_row`, or written by the C loop) in a
    :class:`sim2d.arm_native.RowBuffer`, made columns at the end."""

    def __init__(self, plant: ArmPlant, capacity: int = 1024) -> None:
        self.plant = plant
        self.rows = RowBuffer(capacity)
        self.torque_k: list[int] = []
        self.torque: list[tuple[float, float]] = []

    def record(self) -> tuple[float, ...]:
        row = self.plant.state_row()
        self.rows.append(row)
        return row

    def sensed(self, k: int, tau: tuple[float, float]) -> None:
        self.torque_k.append(k)
        self.torque.append(tau)

    def trajectory(self, dt: float, mus: dict[str, float], events: tuple[Event, ...]) -> Trajectory:
        data = self.rows.array()
        n = len(data)
        t = np.arange(n, dtype=np.float64) * dt
        signals = {name: data[:, i] for i, name in enumerate(signal_names())}
        for c in CONTACT_ENTITIES:
            signals[f"{c}.mu"] = np.full(n, mus[c])
        idx = np.asarray(self.torque_k, dtype=np.int64)
        for k, m in enumerate(("m1", "m2")):
            col = np.full(n, np.nan)
            if self.torque:
                col[idx] = np.asarray(self.torque)[:, k]
            signals[f"{m}.torque"] = col
        return Trajectory(t=t, signals=signals, source="simulated", events=events)


class _Sensor:
    """The run's torque readings: noise drawn from its Generator in blocks.

    Drawing ``(B, 2)`` uniforms at once gives the same numbers, in the same
    order, as ``B`` draws of 2 (numpy's Generator fills arrays element by
    element), so the readings equal :meth:`ArmPlant.sample`'s.
    """

    BLOCK = 512

    def __init__(self, plant: ArmPlant, sensing: TorqueSensing, rng: np.random.Generator) -> None:
        self.plant, self.sensing, self.rng = plant, sensing, rng
        self._u: list[float] = []
        self._i = 0

    def read(self, t: float) -> tuple[ArmSample, tuple[float, float]]:
        i = self._i
        if i >= len(self._u):
            self._u = self.rng.uniform(-1.0, 1.0, size=(self.BLOCK, 2)).ravel().tolist()
            i = 0
        self._i = i + 2
        p = self.plant
        tau = p.sensed(self._u[i], self._u[i + 1], self.sensing)
        th1, th2 = p._theta
        return ArmSample(t, th1, th2, tau[0], tau[1]), tau


# --------------------------------------------------------------------------- runs


#: The twin's default integration: 1 ms steps, one solver pass each. The quasi-static
#: pick moves ≤ 0.4 rad/s; against 8 substeps the object's path differs by 0.12 mm /
#: 0.23° with 1 substep and 0.09 mm / 0.12° with 2, and every event fires at the same
#: sample (docs/sim2d-performance.md, "Substeps").
SIM_CONFIG = SimConfig(dt=1e-3, substeps=1)


def _sim_config(config: SimConfig | None) -> SimConfig:
    return config or SIM_CONFIG


def _rates(command: ArmCommand) -> tuple[float, float]:
    for m in (command.m1, command.m2):
        if m.mode != "velocity":
            raise TippingSimError(f"the sim drives motors by velocity, got a {m.mode} command")
    return (float(command.m1.value), float(command.m2.value))


def _start(
    scene: PickScene, task: Task, schedule: Schedule | None
) -> tuple[Layout, tuple[float, float]]:
    """Initial layout and motor angles: the pick starts as the scene is built; a
    closed-loop place from the pick's ideal end; an open-loop place from the
    plan's last step at the schedule's first angles."""
    if task == "pick":
        return scene.layout, (0.0, 0.0)
    if schedule is None:
        return replace(scene.layout, object_pose=scene.place_pose), scene.place_theta
    pose = scene.plan.steps[-1].pose
    start = (float(pose[0]), float(pose[1]), float(pose[2]))
    th = schedule.theta[0]
    return replace(scene.layout, object_pose=start), (float(th[0]), float(th[1]))


def simulate(
    scene: PickScene,
    *,
    task: Task = "pick",
    mode: Mode = "closed-loop",
    seed: int = 0,
    sensing: TorqueSensing | None = None,
    config: SimConfig | None = None,
    machine_config: PickConfig | PlaceConfig | None = None,
    hold_s: float = HOLD_S,
    max_time_s: float = 40.0,
    readout: Readout = "batched",
    arm: ArmModel | None = None,
) -> TippingResult:
    """Run a pick or place of ``scene`` and classify it (module docstring).

    ``readout`` picks how contacts are read (``"batched"``, or ``"callbacks"``:
    World's callback readout, the reference; physics and readings are the
    same). ``arm``: ``"servo"`` drives the fingers through the direct-drive
    arm's torque-limited servos (:mod:`sim2d.arm_servo`, 0.5 N·m), the
    default in closed loop; ``"rigid"`` puts them on a kinematic body that
    follows the commanded angles whatever the load, the default in open loop
    (the thesis replayed plans on a stiff position-controlled Sawyer, §4.2.3).
    ``config`` defaults to :data:`SIM_CONFIG`; ``sensing`` to
    :class:`TorqueSensing` ``()`` (±20 % noise, read every 10 ms).
    ``machine_config`` replaces the calibrated guards (:func:`sim_pick_config`,
    :func:`sim_place_config`), e.g. with ``PickConfig()`` for the thesis'
    values. ``seed`` seeds the torque noise. Raises :class:`TippingSimError`
    for bad settings.
    """
    if task not in ("pick", "place"):
        raise TippingSimError(f"task must be 'pick' or 'place', got {task!r}")
    if mode not in MODES:
        raise TippingSimError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise TippingSimError(f"seed must be an integer, got {seed!r}")
    hold = check_positive(hold_s, name="hold time", unit="s")
    limit = check_positive(max_time_s, name="max time", unit="s")
    sens = sensing or TorqueSensing()
    cfg = _sim_config(config)
    if arm is None:
        arm = "servo" if mode == "closed-loop" else "rigid"
    schedule = open_loop_schedule(scene, task=task) if mode == "open-loop" else None
    layout, theta0 = _start(scene, task, schedule)
    plant = ArmPlant(
        layout,
        config=cfg,
        filter_time_s=sens.filter_time_s,
        theta0=theta0,
        readout=readout,
        arm=arm,
    )
    every = sens.every(cfg.dt)
    rec = _Recorder(plant, capacity=min(math.ceil(limit / cfg.dt) + 2, 1 << 15))
    sensor = _Sensor(plant, sens, np.random.default_rng(int(seed)))
    wall0 = time.perf_counter()
    if schedule is None:
        events, final_state = _closed_loop(
            scene, task, plant, rec, sensor, every, machine_config, hold, limit
        )
    else:
        events, final_state = _open_loop(schedule, plant, rec, sensor, every, hold, limit)
    wall = time.perf_counter() - wall0
    mus = {"p1": layout.mu, "p2": layout.mu, "ground": layout.mu_ground}
    traj = rec.trajectory(cfg.dt, mus, events)
    outcome, rel = classify(scene, traj, task=task, hold_s=hold)
    loads = (
        float(np.max(np.abs(traj["m1.torque_load"]))),
        float(np.max(np.abs(traj["m2.torque_load"]))),
    )
    errors = {} if schedule is None else plan_error(scene, traj, schedule)
    return TippingResult(
        task=task,
        mode=mode,
        outcome=outcome,
        trajectory=traj,
        final_state=final_state,
        seed=int(seed),
        sensing=sens,
        levels=guard_levels(scene),
        max_load_torque_nm=loads,
        torque_limit_nm=scene.geometry.torque_limit_nm,
        relative_motion_m=rel,
        plan_error=errors,
        wall_time_s=wall,
        arm=arm,
    )


def _fell(row: Sequence[float]) -> bool:
    """Whether the object (recorded ``row``) left the world: not finite or far below the table."""
    x, y = row[0], row[1]
    return not (math.isfinite(x) and math.isfinite(y)) or y < -FELL_OFF_M


def _closed_loop(
    scene: PickScene,
    task: Task,
    plant: ArmPlant,
    rec: _Recorder,
    sensor: _Sensor,
    every: int,
    machine_config: PickConfig | PlaceConfig | None,
    hold: float,
    limit: float,
) -> tuple[tuple[Event, ...], str]:
    """The machine runs on a reading every ``every`` steps; the motors keep the last
    command in between (a controller polling its motors)."""
    machine: PickMachine | PlaceMachine
    if task == "pick":
        pc = machine_config if machine_config is not None else sim_pick_config(scene)
        if not isinstance(pc, PickConfig):
            raise TippingSimError("a pick needs a PickConfig")
        machine = PickMachine(pc)
    else:
        qc = machine_config if machine_config is not None else sim_place_config(scene)
        if not isinstance(qc, PlaceConfig):
            raise TippingSimError("a place needs a PlaceConfig")
        machine = PlaceMachine(qc)
    dt = plant.world.config.dt
    n_max = math.ceil(limit / dt - 1e-9)
    rec.record()
    sample, tau = sensor.read(0.0)
    rec.sensed(0, tau)
    command, _ = machine.step(sample)
    rates = _rates(command)
    hold_end = n_max + 1  # the step at which the hold after the machine is done ends
    rows = rec.rows
    native = native_arm(plant)
    k = 0
    while k < n_max:
        # the steps until the next reading (or the end) at constant rates, in one loop
        n = min(every - k % every, n_max - k, hold_end - k)
        if native is None:
            k += advance(plant, rates, n, rows.rows, fell_below=-FELL_OFF_M)
        else:
            k += native.advance(rates, n, rows, fell_below=-FELL_OFF_M)
        if k % every == 0:
            sample, tau = sensor.read(k * dt)
            rec.sensed(k, tau)
            command, _ = machine.step(sample)
            rates = _rates(command)
            if machine.done and hold_end > n_max:
                hold_end = k + 1
                while (hold_end - k) * dt < hold:  # the first step with (k' − k)·dt ≥ hold
                    hold_end += 1
        if k >= hold_end or _fell(rows.last()):
            break
    return machine.events, machine.state


# --------------------------------------------------------------------------- open loop


def _open_loop(
    schedule: Schedule,
    plant: ArmPlant,
    rec: _Recorder,
    sensor: _Sensor,
    every: int,
    hold: float,
    limit: float,
) -> tuple[tuple[Event, ...], str]:
    dt = plant.world.config.dt
    end = float(schedule.t[-1])
    n = math.ceil(min(end + hold, limit) / dt - 1e-9)
    tt = np.arange(n + 1, dtype=np.float64) * dt
    # the motor targets at every step (np.interp is elementwise: as step by step)
    goal = [np.interp(tt, schedule.t, schedule.theta[:, j]) for j in (0, 1)]
    off1, off2 = (float(v) for v in plant.theta - schedule.theta[0])
    rec.record()
    rec.sensed(0, sensor.read(0.0)[1])
    native = native_arm(plant)
    if native is not None:  # the steps up to each reading in C, towards the same targets
        rows, k = rec.rows, 0
        while k < n:
            m = min(every - k % every, n - k)
            part = (goal[0][k + 1 : k + 1 + m], goal[1][k + 1 : k + 1 + m])
            k += native.advance(
                (0.0, 0.0), m, rows, fell_below=-FELL_OFF_M, targets=part, offsets=(off1, off2)
            )
            if k % every == 0:
                rec.sensed(k, sensor.read(k * dt)[1])
            if _fell(rows.last()):
                break
        return schedule.events, "schedule"
    targets = [g.tolist() for g in goal]
    for k in range(1, n + 1):
        c1, c2 = plant._command
        plant.step(((targets[0][k] + off1 - c1) / dt, (targets[1][k] + off2 - c2) / dt))
        row = rec.record()
        if k % every == 0:
            rec.sensed(k, sensor.read(k * dt)[1])
        if _fell(row):
            break
    return schedule.events, "schedule"


# --------------------------------------------------------------------------- outcome


def relative_motion(vertices: FloatArray, obj: FloatArray, ee: FloatArray) -> float:
    """Largest displacement (m) of an object vertex (n, 2) in the end-effector frame
    between the first and last rows of ``obj``/``ee`` poses (N, 3)."""

    def in_ee(k: int) -> FloatArray:
        w = vertices @ rot2(float(obj[k, 2])).T + obj[k, :2]
        return np.asarray((w - ee[k, :2]) @ rot2(float(ee[k, 2])), dtype=np.float64)

    return float(np.max(np.linalg.norm(in_ee(-1) - in_ee(0), axis=1)))


def classify(
    scene: PickScene, traj: Trajectory, *, task: Task, hold_s: float = HOLD_S
) -> tuple[str, float]:
    """The outcome (see :class:`TippingResult`) and the relative motion over the last ``hold_s``."""
    t = traj.t
    win = t >= t[-1] - hold_s
    end = t >= t[-1] - 0.02
    on_table = bool(np.any(~np.isnan(traj["ground.px"][end])))
    finger = bool(np.any(~np.isnan(traj["p1.px"][end]) | ~np.isnan(traj["p2.px"][end])))
    obj = np.column_stack([traj[f"object.{q}"][win] for q in _FRAME_Q])
    ee = np.column_stack([traj[f"ee.{q}"][win] for q in _FRAME_Q])
    rel = relative_motion(scene.plan.obj.polygon.vertices, obj, ee) if len(obj) else 0.0
    if task == "pick":
        if on_table or not finger:
            return "dropped", rel
        return ("slipped" if rel > SLIP_THRESHOLD_M else "held"), rel
    theta = float(traj["object.theta"][-1])
    upright = abs(near_angle(theta, 0.0)) < UPRIGHT_TOL_RAD
    if not (upright and on_table):
        return "dropped", rel
    x0 = scene.layout.object_pose[0]
    moved = abs(float(traj["object.x"][-1]) - x0)
    # The CLI contract has three outcomes for every task: a place that ends
    # upright on the table where it started is "held" (reported as placed).
    return ("slipped" if moved > SLIP_THRESHOLD_M * 3 else "held"), rel
