"""The sim2d serpentine twin behind the serpentine rig's emulators (thesis ch. 6, §6.2).

One :class:`SerpentineTwin` holds one :class:`sim2d.serpentine.ChainPlant`
(pymunk: the five-link chain, its locks and pawls, the palm and a cylinder from
Table 6.2, docs/sim2d-serpentine.md) and advances it in real time, in the
plant's fixed steps (1 ms, 2 substeps), from a ticker thread and whenever an
emulator asks for a value. Both emulators of the rig read the same twin:

* the IQ module of the tendon actuator ``m1`` (:class:`TendonMotorPlant`, the
  IQ emulator's plant): angle = the motor angle Σφ_k, velocity, torque = the
  tendon torque T·r the servo applies (what the tendon load asks of the motor),
  current = torque / k_t. The emulator adds the ±20 % reading error (§4.2.1);
* the IR force board (:meth:`SerpentineTwin.force_source`, an
  :class:`hardware.ir_sources.ClockedForceSource`): the normal force on each
  link's pad at the frame's time. The board emulator turns it into ADC counts
  through the inverse of the piecewise-quadratic calibration (§6.2.2,
  :meth:`twin.ir_calibration.IRCalibration.raw_from_force`), so a driver
  using the same calibration reads the simulated forces back (up to the 3 N
  saturation, the noise and the 10-bit rounding).

Commands (the IQ module's ``ctrl_*`` entries) drive the twin's tendon servo,
sim2d's torque-limited PD servo (:class:`sim2d.serpentine.MotorModel`), through
the plant's public step ``advance(close)``: each step either advances the
servo's set point at its closing rate (0.5 rad/s) or holds it. ``velocity`` ω*
closes on a fraction ω*/0.5 of the steps so the set point advances at ω* on
average (at most 0.5 rad/s: the twin's servo cannot close faster); ``angle``
θ* closes while the set point is below θ*; ``volts`` V is the no-load speed
V / k_e; ``brake``, ``coast``, ω* ≤ 0 and θ* below the set point hold it. The
tendon cannot push and the chain cannot reopen (sim2d does not model either),
so nothing releases the squeeze. These approximate the IQ controllers on the
twin's servo; they are not a motor model (``hardware.iq_plant.DcMotorPlant``).

Time: the twin's clock starts at its construction (``time.monotonic_ns``);
each facade is told its emulator's clock origin so all read one shared time.
:meth:`SerpentineTwin.records` yields the twin's ground truth as the trial's
``simulated`` source (``/simulated/motors/m1``, ``/simulated/links``,
``/simulated/object_pose``), stamped with the twin's time on the host clock.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hardware.iq_plant import MODES, MotorState, PlantError, past_step
from hardware.ir_sources import ClockedForceSource
from hardware.sources import Record
from sim2d.serpentine import (
    ChainGeometry,
    ChainPlant,
    CylinderSpec,
    RawStep,
    default_controller,
)
from sim2d.serpentine_setup import grasp_cylinders, palm_x, round_object
from sim2d.world import SimConfig
from twin.ir_calibration import IRCalibration, default_sfh9206
from twin.serpentine_fsm import SerpentineGraspController

#: Torque constant = back-EMF constant of the emulated motor, N·m/A (V·s/rad).
KT_NM_PER_A = 0.3
#: Ground truth is kept every this many plant steps (2 ms at dt = 1 ms).
TRUTH_EVERY = 2
#: How far back (s) the IR source can ask for forces the twin has passed.
HISTORY_S = 2.0
#: Ticker period, s: the twin never lags real time by much more than this.
TICK_S = 0.002
SIM_MOTOR_TOPIC = "/simulated/motors/m1"
SIM_LINKS_TOPIC = "/simulated/links"
SIM_POSE_TOPIC = "/simulated/object_pose"
SIM_SIGNALS_TOPIC = "/simulated/signals"


@dataclass(frozen=True)
class SerpentineScene:
    """Which cylinder the twin grasps: a round library object at palm position A/B/C.

    Default: the coffee package (#1, R_O = 50 mm, 0.3 kg, μ = 0.4, Table 6.2) at
    B, the fastest Table 6.2 grasp at A, B or C whose sim2d run takes every edge
    of Fig. 6.9 (A0 close → update, B0 update → close, A1 update → halt): links
    3, 4, 5 close on it, two unlocks (hinges 4, 5), events A0, B0, A0, A1, halt
    at 4.27 s (docs/recording-devices.md, "Decisions").
    """

    object_name: str = "t62-01-coffee-package"
    position: str = "B"
    mu_table: float = 0.3

    def cylinders(self, geometry: ChainGeometry) -> tuple[CylinderSpec, ...]:
        """The cylinder(s) placed against the palm (sim2d.serpentine_setup)."""
        ro = round_object(self.object_name)
        x = palm_x(geometry, position=self.position)
        return grasp_cylinders(ro, geometry=geometry, x_m=x, mu_table=self.mu_table)


class SerpentineTwin:
    """The sim2d serpentine chain shared by the rig's emulators (module docstring).

    ``autopilot=True`` closes the chain under the twin's own Fig. 6.9 machine
    (:func:`sim2d.serpentine.default_controller`, fed the true torque and pad
    forces every step, as :func:`sim2d.serpentine.simulate_grasp` does), for an
    IR board emulated alone (no motor commands); ``regrasp_s`` after the
    machine ends the chain is rebuilt open and the grasp repeats. ``pilot`` is
    that machine (None without the autopilot); ``grasps`` counts the chains built.
    """

    def __init__(
        self,
        scene: SerpentineScene | None = None,
        *,
        geometry: ChainGeometry | None = None,
        config: SimConfig | None = None,
        calibration: IRCalibration | None = None,
        autopilot: bool = False,
        regrasp_s: float = 2.0,
        truth_size: int = 20_000,
    ) -> None:
        if not (math.isfinite(regrasp_s) and regrasp_s >= 0):
            raise PlantError(f"regrasp_s must be a finite number >= 0 s, got {regrasp_s!r}")
        self.scene = scene if scene is not None else SerpentineScene()
        self.geometry = geometry if geometry is not None else ChainGeometry()
        self.config = config if config is not None else SimConfig(dt=1e-3, substeps=2, gravity=0.0)
        self.specs = self.scene.cylinders(self.geometry)
        self.calibration = calibration if calibration is not None else default_sfh9206()
        self.dt_s = float(self.config.dt)
        self.n_links = self.geometry.n_links
        self.autopilot = autopilot
        self.regrasp_s = float(regrasp_s)
        self.origin_ns = time.monotonic_ns()
        self._lock = threading.Lock()
        self._steps = 0
        self._mode = "coast"
        self._target = 0.0
        self._goal = 0.0
        self.commands = 0
        self.grasps = 0
        self._history_t: deque[float] = deque(maxlen=round(HISTORY_S / self.dt_s))
        self._history_f: deque[tuple[float, ...]] = deque(maxlen=round(HISTORY_S / self.dt_s))
        self._history_m: deque[MotorState] = deque(maxlen=round(HISTORY_S / self.dt_s))
        self._truth: deque[tuple[Any, ...]] = deque(maxlen=truth_size)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._build()

    # ---- set-up ---------------------------------------------------------
    def _build(self) -> None:
        """A fresh, open chain (and, with the autopilot, a fresh machine)."""
        self.plant = ChainPlant(self.specs, geometry=self.geometry, config=self.config)
        self.close_rate_rad_s = float(self.plant.motor.close_rate_rad_s)
        self._grasp_t0 = self._steps * self.dt_s
        self._goal = self.plant.set_point
        self.pilot = self.grasp_controller() if self.autopilot else None
        self._pilot_close = True
        self._pilot_done_at: float | None = None
        self.grasps += 1
        self._raw: RawStep = self.plant.advance(False)  # settle one step: a reading exists
        self._steps += 1

    def grasp_controller(self) -> SerpentineGraspController:
        """A fresh Fig. 6.9 machine for the scene: what ``simulate_grasp`` would run."""
        ctrl = default_controller(self.specs, self.geometry)
        assert isinstance(ctrl, SerpentineGraspController)
        return ctrl

    @property
    def label(self) -> str:
        """The object in the trial spec."""
        s = self.specs[0]
        return (
            f"{self.scene.object_name}: cylinder R {float(s.radius_m) * 1e3:g} mm, "
            f"{float(s.mass_kg):g} kg, at palm position {self.scene.position} "
            "(sim2d serpentine twin, emulated)"
        )

    @property
    def mu(self) -> float:
        """Object–link friction μ of the scene's cylinder."""
        return float(self.specs[0].mu)

    def start(self) -> SerpentineTwin:
        """Start the ticker that keeps the twin at real time (idempotent)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._tick, name="serpentine-twin", daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        """Stop the ticker."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def _tick(self) -> None:
        while not self._stop.wait(TICK_S):
            self.advance_to((time.monotonic_ns() - self.origin_ns) / 1e9)

    # ---- time -----------------------------------------------------------
    @property
    def time_s(self) -> float:
        """Twin time reached, s since construction."""
        return self._steps * self.dt_s

    def advance_to(self, t_s: float) -> None:
        """Step the chain until twin time ``t_s`` (s since construction; never backwards)."""
        with self._lock:
            self._advance(t_s)

    def _advance(self, t_s: float) -> None:
        dt = self.dt_s
        while (self._steps + 1) * dt <= t_s + 1e-12:
            self._step_once()

    def _close_now(self) -> bool:
        """Close (advance the servo set point) this step, or hold it (module docstring)."""
        if self.pilot is not None:
            return self._pilot_close
        mode, target, sp = self._mode, self._target, self.plant.set_point
        if mode == "angle":
            return sp < target
        if mode in ("velocity", "volts"):
            w = target if mode == "velocity" else target / KT_NM_PER_A
            if w <= 0:
                return False
            # the set point follows a goal moving at ω*, never more than one step behind it
            self._goal = min(self._goal + w * self.dt_s, sp + w * self.dt_s)
            return sp < self._goal
        return False  # brake, coast

    def _step_once(self) -> None:
        raw = self.plant.advance(self._close_now())
        self._raw = raw
        self._steps += 1
        t = self._steps * self.dt_s
        pads = tuple(raw.pad_forces)
        self._history_t.append(t)
        self._history_f.append(pads)
        angle, velocity = self._motor(raw)
        tau = float(raw.motor_torque)
        self._history_m.append(MotorState(float(angle), float(velocity), tau, tau / KT_NM_PER_A))
        if self._steps % TRUTH_EVERY == 0:
            self._truth.append(
                (t, angle, velocity, raw.motor_torque, pads, self._hinges(raw), raw.locked,
                 self.plant.set_point)
            )  # fmt: skip
        if self.pilot is not None:
            self._drive_pilot(t, angle, raw.motor_torque, pads)

    def _drive_pilot(self, t: float, angle: float, torque: float, pads: Sequence[float]) -> None:
        pilot = self.pilot
        assert pilot is not None
        if not pilot.done:
            cmd, _ = pilot.step(t - self._grasp_t0, angle, torque, pads)
            self._pilot_close = cmd.action == "close"
            if pilot.done:
                self._pilot_done_at = t
        elif self._pilot_done_at is not None and t - self._pilot_done_at >= self.regrasp_s:
            self._build()

    def _motor(self, raw: RawStep) -> tuple[float, float]:
        """Motor angle Σφ_k = θ_open − θ_n (rad) and its rate −ω_n (rad/s) of one step."""
        n = self.n_links
        return (
            self.geometry.open_angle_rad - raw.bodies[4 * (n - 1)],
            -raw.bodies[4 * n - 1],
        )

    def _hinges(self, raw: RawStep) -> tuple[float, ...]:
        """Closing angles φ_1 … φ_n (rad) of one step."""
        a = raw.bodies[0 : 4 * self.n_links : 4]
        return (self.geometry.open_angle_rad - a[0], *(a[k - 1] - a[k] for k in range(1, len(a))))

    # ---- the motor ------------------------------------------------------
    def motor_state(self, t_s: float) -> MotorState:
        """The tendon actuator at twin time ``t_s``: the step at or before it, advancing
        the twin if ``t_s`` is ahead, else from the last ``HISTORY_S`` s (the ticker may
        have stepped past the time the module's emulator took: a newer state would be
        a reply torn from its ``system_control.time``, as ``hardware.sim_plants``)."""
        with self._lock:
            self._advance(t_s)
            k = past_step(self._history_t, t_s)
            if k is not None:
                return self._history_m[k]
            angle, velocity = self._motor(self._raw)
            tau = float(self._raw.motor_torque)
        return MotorState(float(angle), float(velocity), tau, tau / KT_NM_PER_A)

    def command(self, mode: str, value: float | None, *, t_s: float) -> None:
        """The motor switches to ``mode`` (set point ``value``) at twin time ``t_s``."""
        if mode not in MODES:
            raise PlantError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        if mode in ("angle", "velocity", "volts") and (
            value is None or not math.isfinite(float(value))
        ):
            raise PlantError(f"a {mode} command needs a finite value, got {value!r}")
        with self._lock:
            self._advance(t_s)
            if mode != self._mode:
                self._goal = self.plant.set_point
            self._mode = mode
            self._target = 0.0 if value is None else float(value)
            self.commands += 1

    @property
    def mode(self) -> str:
        """The motor's control mode."""
        return self._mode

    def motor_plant(self) -> TendonMotorPlant:
        """The IQ emulator's plant for ``m1``."""
        return TendonMotorPlant(self)

    # ---- the force board ------------------------------------------------
    def pad_forces(self, t_s: float) -> tuple[float, ...]:
        """Normal force (N) on each link's pad at twin time ``t_s``: the step at or before it
        (advancing the twin if ``t_s`` is ahead; the last ``HISTORY_S`` s otherwise)."""
        with self._lock:
            self._advance(t_s)
            k = past_step(self._history_t, t_s)
            return tuple(self._raw.pad_forces) if k is None else self._history_f[k]

    def forces_at_monotonic(self, t_mono_s: float) -> tuple[float, ...]:
        """:meth:`pad_forces` at host time ``t_mono_s`` (``time.monotonic()``)."""
        return self.pad_forces(t_mono_s - self.origin_ns / 1e9)

    def force_source(self) -> ClockedForceSource:
        """The IR board emulator's force source (aligned to its clock when it starts)."""
        return ClockedForceSource(self.forces_at_monotonic, self.n_links)

    # ---- ground truth ---------------------------------------------------
    def object_pose(self) -> tuple[float, float, float]:
        """The (first) cylinder's pose (x m, y m, θ rad) now: ground truth for reports."""
        with self._lock:
            return self._pose()

    def _pose(self) -> tuple[float, float, float]:
        r = 4 * self.n_links
        b = self._raw.bodies
        return (float(b[r + 1]), float(b[r + 2]), float(b[r]))

    def records(self, *, t0_mono_ns: int, stop: threading.Event) -> Iterator[Record]:
        """The twin's ground truth from ``t0_mono_ns`` on (``simulated`` source), until ``stop``.

        Every 2 ms: ``twin.MotorState`` of m1, ``twin.LinkForces`` (true pad
        forces, the noise-free counts the board's calibration inverts them to,
        the hinge angles φ_k) and ``twin.Signals`` (``m1.angle_setpoint``, the
        servo's set point; ``link<k>.locked``, 1 while hinge k is held by its
        lock or pawl, as sim2d records them), stamped at the twin's time on the
        host clock; the cylinder's ``twin.ObjectPose`` once per batch (~10 ms).
        """
        while not stop.is_set():
            rows: list[tuple[Any, ...]] = []
            with self._lock:
                while self._truth:
                    rows.append(self._truth.popleft())
                pose = self._pose()
            if not rows:
                stop.wait(0.01)
                continue
            yield from self._to_records(rows, pose, t0_mono_ns)

    def _to_records(
        self, rows: list[tuple[Any, ...]], pose: tuple[float, float, float], t0_mono_ns: int
    ) -> Iterator[Record]:
        forces = np.array([r[4] for r in rows], dtype=np.float64)
        counts = np.asarray(self.calibration.raw_from_force(forces), dtype=np.float64)
        for i, (t, angle, velocity, torque, pads, hinges, locked, sp) in enumerate(rows):
            mono = self.origin_ns + round(t * 1e9)
            if mono < t0_mono_ns:
                continue
            yield Record(
                SIM_MOTOR_TOPIC,
                "twin.MotorState",
                {
                    "name": "m1",
                    "device_time_s": t,
                    "angle_rad": angle,
                    "velocity_rad_s": velocity,
                    "torque_nm": torque,
                    "current_a": torque / KT_NM_PER_A,
                },
                None,
                mono,
            )
            yield Record(
                SIM_LINKS_TOPIC,
                "twin.LinkForces",
                {
                    "device_time_s": t,
                    "raw": counts[i].tolist(),
                    "force_n": list(pads),
                    "angle_rad": list(hinges),
                },
                None,
                mono,
            )
            values = {"m1.angle_setpoint": sp}
            values.update({f"link{k + 1}.locked": float(v) for k, v in enumerate(locked)})
            yield Record(SIM_SIGNALS_TOPIC, "twin.Signals", {"values": values}, None, mono)
        last_mono = self.origin_ns + round(rows[-1][0] * 1e9)
        if last_mono >= t0_mono_ns:
            x, y, th = pose
            payload = {"device_time_s": rows[-1][0], "x_m": x, "y_m": y, "theta_rad": th,
                       "tracker": "sim2d serpentine twin"}  # fmt: skip
            yield Record(SIM_POSE_TOPIC, "twin.ObjectPose", payload, None, last_mono)


class TendonMotorPlant:
    """The tendon actuator of a :class:`SerpentineTwin`, as the IQ emulator's plant.

    ``offset_s`` maps the emulator's time (s since its clock origin) onto the
    twin's; set it with :meth:`align` once the emulator exists.
    """

    def __init__(self, twin: SerpentineTwin) -> None:
        self.twin = twin
        self.offset_s = (time.monotonic_ns() - twin.origin_ns) / 1e9

    def align(self, emulator_origin_ns: int) -> None:
        """Use the emulator's clock origin (``IqEmulator.clock_origin_ns``)."""
        self.offset_s = (emulator_origin_ns - self.twin.origin_ns) / 1e9

    def state(self, t_s: float) -> MotorState:
        """Advance the twin to emulator time ``t_s`` and read the motor."""
        return self.twin.motor_state(t_s + self.offset_s)

    def command(self, mode: str, value: float | None, *, t_s: float) -> None:
        """A command arriving at emulator time ``t_s``."""
        self.twin.command(mode, value, t_s=t_s + self.offset_s)


__all__ = [
    "KT_NM_PER_A",
    "SIM_LINKS_TOPIC",
    "SIM_MOTOR_TOPIC",
    "SIM_POSE_TOPIC",
    "SIM_SIGNALS_TOPIC",
    "SerpentineScene",
    "SerpentineTwin",
    "TendonMotorPlant",
]
