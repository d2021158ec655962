"""sim2d-backed plants for the IQ emulator: the pick twin's arm motors M1 and M2.

The IQ emulator (:mod:`hardware.iq_emulator`) samples one *plant* per motor
(``state(t_s)``, ``command(mode, value, *, t_s)``, docs/hardware-iq.md). The
direct-drive arm's two motors are coupled through the object they tip, so both
emulated modules share one :class:`PickTwin`: the sim2d pick twin
(:class:`sim2d.arm_plant.ArmPlant` — the object, the table and the arm's two
fingers in pymunk, §4.2.1) advanced in real time, in its own fixed steps
(``SimConfig.dt``, 1 ms), whenever either module is asked for a value.

What a module reads (SI units): angle θ_k and velocity of motor k (the twin's
motors are ideal velocity servos, §4.2.1's direct drive), torque = the load
torque ``τ = −Jᵀ f`` of the finger contact forces through the twin's current
low-pass (10 ms) plus the no-load torque (0 here), current = torque / k_t. The
emulator adds the ±20 % reading error of §4.2.1 (``SensorNoise``), so the twin
adds none.

Commands map onto the servo: ``velocity`` ω* (rad/s) directly; ``angle`` θ*
as ``ω = clip((θ* − θ) / 50 ms, ±2 rad/s)``; ``volts`` V as the no-load speed
``V / k_e`` (k_e = k_t = 0.3 V·s/rad, hardware.iq_plant's default motor);
``brake`` and ``coast`` stop the servo (ω = 0: an ideal servo has no free-wheel).
These are approximations of the IQ controllers on an ideal arm, not a motor model.

Time: the twin's clock starts at its construction (monotonic); each facade is
told its emulator's clock origin (:meth:`ArmMotorPlant.align`) so both modules
sample one shared time.

The emulated camera of ``twin record --emulate pick`` renders the object's
pose at its frames' times through :class:`TwinPoseSource` (the twin keeps
:data:`HISTORY_S` of poses, so a frame rendered after the motors moved the twin
on still shows the pose of its own time). :meth:`PickTwin.records` yields the
twin's ground truth (``/simulated/motors/m1``, ``m2``, ``/simulated/object_pose``
every 2 ms) for a recording that asks for it (``twin record --truth``).
"""

from __future__ import annotations

import bisect
import math
import threading
import time
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass

from hardware.iq_plant import MODES, MotorState, PlantError, past_step
from hardware.sources import Record
from sim2d.arm_plant import ArmPlant
from sim2d.tipping_scene import PickScene, pick_scene, sim_pick_config
from sim2d.world import SimConfig
from twin.geometry import PlanarObject, Polygon
from twin.pick_fsm import PickConfig

#: Torque constant = back-EMF constant of the emulated motors, N·m/A (V·s/rad).
KT_NM_PER_A = 0.3
#: Angle mode: time constant (s) and rate limit (rad/s) of the servo to θ*.
ANGLE_TAU_S = 0.05
ANGLE_MAX_RAD_S = 2.0
#: Torque low-pass of the module's current estimate, s (as sim2d.tipping's default).
FILTER_TIME_S = 0.01
#: Lift of the default pick, m (the open-loop replay's lift, ``twin sim pick``'s default).
LIFT_HEIGHT_M = 0.02
#: How far back (s) :meth:`PickTwin.pose_at` can look at poses the twin has passed.
HISTORY_S = 2.0
#: Ground truth is kept every this many twin steps (2 ms at dt = 1 ms).
TRUTH_EVERY = 2
SIM_MOTOR_TOPIC = "/simulated/motors/{name}"
SIM_POSE_TOPIC = "/simulated/object_pose"


@dataclass(frozen=True)
class BoxScene:
    """The default pick: a 0.06 × 0.2 m box of 0.3 kg, fingers δ = 0.09 m apart, μ 0.5.

    Finger C1 at ``q`` and C2 at ``r`` (object frame, m) on the box's left and
    right edges — the scene sim2d's tipping tests pick with the thesis' four
    motions (Fig. 4.8).
    """

    width_m: float = 0.06
    height_m: float = 0.2
    mass_kg: float = 0.3
    delta_m: float = 0.09
    mu: float = 0.5

    @property
    def q(self) -> tuple[float, float]:
        """Finger C1 on the left edge (object frame, m)."""
        return (-self.width_m / 2, 0.075)

    @property
    def r(self) -> tuple[float, float]:
        """Finger C2 on the right edge, δ from C1 (object frame, m)."""
        return (self.width_m / 2, 0.075 + math.sqrt(self.delta_m**2 - self.width_m**2))

    @property
    def label(self) -> str:
        """The object's name in the trial spec."""
        return (
            f"box {self.width_m:g} x {self.height_m:g} m, {self.mass_kg:g} kg "
            "(sim2d pick twin, emulated)"
        )


def default_pick_scene(box: BoxScene | None = None) -> PickScene:
    """Plan the pick of ``box`` (ch. 4 planner) and place the arm for it (sim2d)."""
    from twin.quasistatic import plan_pick

    b = box or BoxScene()
    obj = PlanarObject(Polygon.box(b.width_m, b.height_m), mass=b.mass_kg)
    plan = plan_pick(obj, q=b.q, r=b.r, delta=b.delta_m, mu=b.mu, lift_height=LIFT_HEIGHT_M)
    return pick_scene(plan)


def pick_machine_config(scene: PickScene) -> PickConfig:
    """The Fig. 4.8 machine with guards calibrated to the twin (sim2d.tipping_scene)."""
    return sim_pick_config(scene)


class PickTwin:
    """The sim2d pick twin shared by the emulated modules of M1 and M2 (module docstring).

    Ground truth is kept (up to ``truth_size`` rows until read) once :meth:`records` runs.
    """

    def __init__(
        self, scene: PickScene, *, config: SimConfig | None = None, truth_size: int = 20_000
    ) -> None:
        self.scene = scene
        self.plant = ArmPlant(
            scene.layout,
            config=config or SimConfig(dt=1e-3, substeps=2),
            filter_time_s=FILTER_TIME_S,
            theta0=(0.0, 0.0),
        )
        self.dt_s = float(self.plant.world.config.dt)
        self.origin_ns = time.monotonic_ns()
        self._lock = threading.Lock()
        self._steps = 0
        self._modes = ["coast", "coast"]
        self._targets = [0.0, 0.0]
        self.commands = 0
        n = round(HISTORY_S / self.dt_s) + 1
        self._history_t: deque[float] = deque([0.0], maxlen=n)
        self._history_p: deque[tuple[float, float, float]] = deque([self._pose()], maxlen=n)
        self._history_m: deque[tuple[float, ...]] = deque([self._motors()], maxlen=n)
        self._truth: deque[tuple[float, ...]] = deque(maxlen=max(int(truth_size), 1))
        self._keep_truth = False

    @property
    def time_s(self) -> float:
        """Twin time reached, s since construction."""
        return self._steps * self.dt_s

    def motor_plants(self) -> dict[str, ArmMotorPlant]:
        """The per-motor plants ``{"m1": …, "m2": …}`` for :func:`hardware.iq_emulator.emulate`."""
        return {"m1": ArmMotorPlant(self, 0), "m2": ArmMotorPlant(self, 1)}

    def _rate(self, k: int) -> float:
        mode, target = self._modes[k], self._targets[k]
        if mode == "velocity":
            return target
        if mode == "angle":
            err = target - float(self.plant.theta[k])
            return min(max(err / ANGLE_TAU_S, -ANGLE_MAX_RAD_S), ANGLE_MAX_RAD_S)
        if mode == "volts":
            return target / KT_NM_PER_A
        return 0.0  # brake, coast

    def _advance(self, t_s: float) -> None:
        dt = self.dt_s
        while (self._steps + 1) * dt <= t_s + 1e-12:
            self.plant.step((self._rate(0), self._rate(1)))
            self._steps += 1
            t, pose = self._steps * dt, self._pose()
            self._history_t.append(t)
            self._history_p.append(pose)
            motors = self._motors()
            self._history_m.append(motors)
            if self._keep_truth and self._steps % TRUTH_EVERY == 0:
                self._truth.append((t, *motors, *pose))

    def _motors(self) -> tuple[float, float, float, float, float, float]:
        """(θ1, θ2, ω1, ω2, τ1, τ2) now: rad, rad/s, N·m through the module's filter."""
        p = self.plant
        th, w, tau = p.theta, p.rates, p.filtered
        return (float(th[0]), float(th[1]), float(w[0]), float(w[1]),
                float(tau[0]), float(tau[1]))  # fmt: skip

    def _pose(self) -> tuple[float, float, float]:
        x, y, th = self.plant.world.pose("object")
        return (float(x), float(y), float(th))

    def advance_to(self, t_s: float) -> None:
        """Step the twin until twin time ``t_s`` (never backwards)."""
        with self._lock:
            self._advance(t_s)

    def now_s(self) -> float:
        """Twin time of the host clock now, s (the twin may not have reached it)."""
        return (time.monotonic_ns() - self.origin_ns) / 1e9

    def state(self, k: int, t_s: float) -> MotorState:
        """Motor ``k``'s state at twin time ``t_s``: the state after the last step at or
        before ``t_s``, advancing the twin to it.

        Both modules share the twin, so one module's emulator may ask for a time the
        other's has already stepped past (its thread was held up between taking the
        time and reading the state). It then gets the state of *its* time from the
        history, not the twin's newer one: a reply whose angle were newer than its
        ``system_control.time`` would be a torn sample (measured before this: angles
        0.05-0.08 rad off their time after a 150 ms stall).
        """
        with self._lock:
            self._advance(t_s)
            i = past_step(self._history_t, t_s)
            m = self._motors() if i is None else self._history_m[i]
        tau = m[4 + k]
        return MotorState(m[k], m[2 + k], tau, tau / KT_NM_PER_A)

    def command(self, k: int, mode: str, value: float | None, *, t_s: float) -> None:
        """Motor ``k`` switches to ``mode`` (set point ``value``) at twin time ``t_s``."""
        if mode not in MODES:
            raise PlantError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        if mode in ("angle", "velocity", "volts") and (
            value is None or not math.isfinite(float(value))
        ):
            raise PlantError(f"a {mode} command needs a finite value, got {value!r}")
        with self._lock:
            self._advance(t_s)
            self._modes[k] = mode
            self._targets[k] = 0.0 if value is None else float(value)
            self.commands += 1

    def object_pose(self) -> tuple[float, float, float]:
        """The object frame's pose (x m, y m, θ rad) in the twin now: ground truth for
        reports, never recorded as a measurement."""
        with self._lock:
            return self._pose()

    def pose_at(self, t_s: float) -> tuple[float, float, float]:
        """The object frame's pose (x m, y m, θ rad) at twin time ``t_s``: advancing the
        twin if it is ahead, else interpolated (linearly) between the steps around it in
        the last :data:`HISTORY_S` (the oldest kept pose before that)."""
        with self._lock:
            self._advance(t_s)
            ts, ps = self._history_t, self._history_p
            if t_s >= ts[-1]:
                return ps[-1]
            k = bisect.bisect_right(ts, t_s)
            if k == 0:
                return ps[0]
            t0, t1 = ts[k - 1], ts[k]
            a, b = ps[k - 1], ps[k]
        w = (t_s - t0) / (t1 - t0)
        return (a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2]))

    def records(self, *, t0_mono_ns: int, stop: threading.Event) -> Iterator[Record]:
        """The twin's ground truth from ``t0_mono_ns`` on, as the ``simulated`` source.

        Every 2 ms of twin time: ``twin.MotorState`` of m1 and m2 (the true angle,
        rate and load torque through the 10 ms filter, no reading error) and the
        object's ``twin.ObjectPose``, stamped at the twin's time on the host clock.
        Every 10 ms it also advances the twin to the host clock, so the truth flows
        while no module is read (both unplugged).
        """
        with self._lock:
            self._keep_truth = True
        while not stop.is_set():
            self.advance_to(self.now_s())
            with self._lock:
                rows = list(self._truth)
                self._truth.clear()
            for row in rows:
                mono = self.origin_ns + round(row[0] * 1e9)
                if mono >= t0_mono_ns:
                    yield from _truth_records(row, mono)
            stop.wait(0.01)


def _truth_records(row: tuple[float, ...], mono_ns: int) -> Iterator[Record]:
    t, th1, th2, w1, w2, tau1, tau2, x, y, th = row
    for name, a, w, tau in (("m1", th1, w1, tau1), ("m2", th2, w2, tau2)):
        payload = {"name": name, "device_time_s": t, "angle_rad": a, "velocity_rad_s": w,
                   "torque_nm": tau, "current_a": tau / KT_NM_PER_A}  # fmt: skip
        yield Record(SIM_MOTOR_TOPIC.format(name=name), "twin.MotorState", payload, None, mono_ns)
    pose = {"device_time_s": t, "x_m": x, "y_m": y, "theta_rad": th,
            "tracker": "sim2d pick twin (ground truth)"}  # fmt: skip
    yield Record(SIM_POSE_TOPIC, "twin.ObjectPose", pose, None, mono_ns)


class TwinPoseSource:
    """The pick twin's object pose on a camera's clock, for the camera emulator.

    A :class:`hardware.camera_sources.PoseSource`: camera time ``t`` (s since
    ``origin_ns``, ``time.monotonic_ns()``) is twin time
    ``t + (origin_ns − twin.origin_ns) / 1e9``. Set :attr:`origin_ns` to the
    camera's (:meth:`hardware.camera_realtime.RealtimeCamera.align`) whenever it moves.
    """

    t_start_s = 0.0
    t_end_s = math.inf

    def __init__(self, twin: PickTwin, origin_ns: int) -> None:
        self.twin = twin
        self.origin_ns = int(origin_ns)

    def pose_at(self, t_s: float) -> tuple[float, float, float]:
        """The twin's object pose at camera time ``t_s``."""
        return self.twin.pose_at(t_s + (self.origin_ns - self.twin.origin_ns) / 1e9)


class ArmMotorPlant:
    """One motor of a :class:`PickTwin`, as the IQ emulator's plant.

    ``offset_s`` maps the emulator's time (s since its clock origin) onto the
    twin's; set it with :meth:`align` once the emulator exists.
    """

    def __init__(self, twin: PickTwin, index: int) -> None:
        if index not in (0, 1):
            raise PlantError(f"the arm has motors 0 (M1) and 1 (M2), got {index!r}")
        self.twin = twin
        self.index = index
        self.offset_s = 0.0

    def align(self, emulator_origin_ns: int) -> None:
        """Use the emulator's clock origin (``IqEmulator.clock_origin_ns``)."""
        self.offset_s = (emulator_origin_ns - self.twin.origin_ns) / 1e9

    def state(self, t_s: float) -> MotorState:
        """Advance the shared twin to emulator time ``t_s`` and read this motor."""
        return self.twin.state(self.index, t_s + self.offset_s)

    def command(self, mode: str, value: float | None, *, t_s: float) -> None:
        """A command arriving at emulator time ``t_s``."""
        self.twin.command(self.index, mode, value, t_s=t_s + self.offset_s)


__all__ = [
    "ArmMotorPlant",
    "BoxScene",
    "PickTwin",
    "TwinPoseSource",
    "default_pick_scene",
    "pick_machine_config",
]
