"""Plants behind the IQ emulator: what the emulated motor *is*.

The emulator (:mod:`hardware.iq_emulator`) speaks IQUART; the physics comes
from a *plant* with a tiny interface (:class:`MotorPlant`):

* ``state(t_s) -> MotorState`` — advance to time ``t_s`` (s since the emulator
  started; never decreasing) and return angle, velocity, torque and current;
* ``command(mode, value, *, t_s)`` — a command arriving at ``t_s``: ``mode`` is
  ``"angle"`` (rad), ``"velocity"`` (rad/s), ``"volts"`` (V), ``"coast"`` or
  ``"brake"`` (value ``None``).

Any object with those two methods works, e.g. an adapter that steps a sim2d
scenario to ``t_s`` and reads the joint (docs/hardware-iq.md). Shipped here:
:class:`DcMotorPlant`, a first-principles brushless motor with the IQ module's
controllers (the thesis' GBM6212H-150T: torque limit 0.5 N·m, §4.2.1, §6.2.1;
the IQ controller runs its PID at 2 kHz, which is the integration step):

* controllers (volts out, like the module's ``angle_Kp`` in V/rad):
  angle ``V = Kp (θ* − θ) + Ki ∫(θ* − θ) dt − Kd ω``;
  velocity ``V = k_e ω* + Kv (ω* − ω)``; volts ``V = V*``; all clipped to
  ``± supply_v``;
* winding (inductance neglected, τ_e = L/R ≪ 0.5 ms): ``i = (V − k_e ω) / R``,
  clipped to ``± τ_max / k_t``; brake shorts the phases (``V = 0``), coast
  opens them (``i = 0``);
* rotor: ``J ω̇ = k_t i − b ω + τ_load(t, θ, ω)`` (semi-implicit Euler).

All units SI: rad, rad/s, N·m, A, V, s.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal, Protocol

from twin.errors import TwinInputError

Mode = Literal["angle", "velocity", "volts", "coast", "brake"]
MODES: tuple[str, ...] = ("angle", "velocity", "volts", "coast", "brake")
#: Signature of an external load: ``(t_s, angle_rad, velocity_rad_s) -> torque_nm``.
LoadFn = Callable[[float, float, float], float]


class PlantError(TwinInputError):
    """A plant parameter or command that cannot be used."""


@dataclass(frozen=True)
class MotorState:
    """What the motor is doing: angle (rad), velocity (rad/s), torque (N·m), current (A)."""

    angle_rad: float
    velocity_rad_s: float
    torque_nm: float
    current_a: float


def past_step(times: Sequence[float], t_s: float) -> int | None:
    """Index in ``times`` (a twin's step times, ascending) of the last step at or before
    ``t_s``; None when ``t_s`` is at or after the newest step (the twin's present state
    answers), 0 when it is older than the history kept.

    The emulated rigs' twins answer a read for a time they have stepped past from
    their history, so a reply carries the state of its own time
    (docs/recording-devices.md, "Torn samples").
    """
    if not times or t_s >= times[-1] - 1e-12:
        return None
    return max(bisect.bisect_right(times, t_s + 1e-12) - 1, 0)


class MotorPlant(Protocol):
    """The interface the emulator needs (see the module docstring)."""

    def state(self, t_s: float) -> MotorState:
        """Advance to ``t_s`` (non-decreasing) and return the state."""
        ...

    def command(self, mode: str, value: float | None, *, t_s: float) -> None:
        """Apply a command that arrives at ``t_s``."""
        ...


def _positive(value: float, name: str, unit: str) -> float:
    v = float(value)
    if not (v > 0 and math.isfinite(v)):
        raise PlantError(f"{name} must be a positive number of {unit}, got {value!r}")
    return v


def _non_negative(value: float, name: str, unit: str) -> float:
    v = float(value)
    if not (v >= 0 and math.isfinite(v)):
        raise PlantError(f"{name} must be a non-negative number of {unit}, got {value!r}")
    return v


@dataclass(frozen=True)
class DcMotorParams:
    """Parameters of :class:`DcMotorPlant` (SI units; defaults near a GBM6212H-150T).

    ``kt_nm_per_a`` is both the torque constant and the back-EMF constant
    (V·s/rad) of an ideal motor. ``dt_s`` is the controller / integration step.
    """

    inertia_kgm2: float = 2.0e-4
    viscous_nms: float = 2.0e-3
    kt_nm_per_a: float = 0.3
    resistance_ohm: float = 10.0
    torque_limit_nm: float = 0.5
    supply_v: float = 24.0
    angle_kp_v_per_rad: float = 20.0
    angle_ki_v_per_rad_s: float = 0.0
    angle_kd_v_per_rad_s: float = 0.5
    velocity_kp_v_per_rad_s: float = 2.0
    dt_s: float = 5.0e-4

    def __post_init__(self) -> None:
        _positive(self.inertia_kgm2, "inertia_kgm2", "kg·m²")
        _non_negative(self.viscous_nms, "viscous_nms", "N·m·s/rad")
        _positive(self.kt_nm_per_a, "kt_nm_per_a", "N·m/A")
        _positive(self.resistance_ohm, "resistance_ohm", "ohm")
        _positive(self.torque_limit_nm, "torque_limit_nm", "N·m")
        _positive(self.supply_v, "supply_v", "V")
        _non_negative(self.angle_kp_v_per_rad, "angle_kp_v_per_rad", "V/rad")
        _non_negative(self.angle_ki_v_per_rad_s, "angle_ki_v_per_rad_s", "V/(rad·s)")
        _non_negative(self.angle_kd_v_per_rad_s, "angle_kd_v_per_rad_s", "V·s/rad")
        _non_negative(self.velocity_kp_v_per_rad_s, "velocity_kp_v_per_rad_s", "V·s/rad")
        _positive(self.dt_s, "dt_s", "s")


class DcMotorPlant:
    """A torque-limited brushless motor with the IQ module's controllers (module docstring)."""

    def __init__(
        self,
        params: DcMotorParams | None = None,
        *,
        load: LoadFn | None = None,
        angle_rad: float = 0.0,
    ) -> None:
        self.params = p = params if params is not None else DcMotorParams()
        self.load = load
        self._t = 0.0
        self._theta = float(angle_rad)
        self._omega = 0.0
        self._current = 0.0
        self._mode: str = "coast"
        self._target = 0.0
        self._integral = 0.0
        self._i_max = p.torque_limit_nm / p.kt_nm_per_a
        self.kp = p.angle_kp_v_per_rad
        self.ki = p.angle_ki_v_per_rad_s
        self.kd = p.angle_kd_v_per_rad_s

    @property
    def time_s(self) -> float:
        """Time (s) the plant has been advanced to."""
        return self._t

    @property
    def mode(self) -> str:
        """The active control mode."""
        return self._mode

    def set_gains(
        self, *, kp: float | None = None, ki: float | None = None, kd: float | None = None
    ) -> None:
        """Change the angle controller's gains (V/rad, V/(rad·s), V·s/rad)."""
        if kp is not None:
            self.kp = _non_negative(kp, "angle_Kp", "V/rad")
        if ki is not None:
            self.ki = _non_negative(ki, "angle_Ki", "V/(rad·s)")
        if kd is not None:
            self.kd = _non_negative(kd, "angle_Kd", "V·s/rad")

    def command(self, mode: str, value: float | None, *, t_s: float) -> None:
        """Switch to ``mode`` with set point ``value`` at time ``t_s`` (after advancing to it)."""
        if mode not in MODES:
            raise PlantError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        if mode in ("angle", "velocity", "volts"):
            if value is None or not math.isfinite(float(value)):
                raise PlantError(f"a {mode} command needs a finite value, got {value!r}")
        self.state(t_s)
        if mode != self._mode or mode != "angle":
            self._integral = 0.0
        self._mode = mode
        self._target = 0.0 if value is None else float(value)

    def _volts(self) -> float:
        p = self.params
        if self._mode == "angle":
            err = self._target - self._theta
            self._integral += err * p.dt_s
            v = self.kp * err + self.ki * self._integral - self.kd * self._omega
        elif self._mode == "velocity":
            w = self._target
            v = p.kt_nm_per_a * w + p.velocity_kp_v_per_rad_s * (w - self._omega)
        elif self._mode == "volts":
            v = self._target
        else:  # brake: phases shorted
            v = 0.0
        return min(max(v, -p.supply_v), p.supply_v)

    def _step(self) -> None:
        p = self.params
        if self._mode == "coast":
            i = 0.0
        else:
            i = (self._volts() - p.kt_nm_per_a * self._omega) / p.resistance_ohm
            i = min(max(i, -self._i_max), self._i_max)
        tau = p.kt_nm_per_a * i
        ext = 0.0 if self.load is None else float(self.load(self._t, self._theta, self._omega))
        self._omega += (tau - p.viscous_nms * self._omega + ext) * p.dt_s / p.inertia_kgm2
        self._theta += self._omega * p.dt_s
        self._current = i
        self._t += p.dt_s

    def state(self, t_s: float) -> MotorState:
        """Advance in whole controller steps to ``t_s`` and return the state."""
        dt = self.params.dt_s
        while self._t + dt <= t_s + 1e-12:
            self._step()
        kt = self.params.kt_nm_per_a
        return MotorState(self._theta, self._omega, kt * self._current, self._current)


# --- scenario presets -----------------------------------------------------------------------

SCENARIOS: tuple[str, ...] = ("pick", "dynamic", "serpentine")


def _gravity_load(mass_kg: float, lever_m: float) -> LoadFn:
    """Gravity on a link of ``mass_kg``, CoM ``lever_m`` from the axis (θ = 0: horizontal)."""
    g = 9.81

    def load(t_s: float, angle_rad: float, velocity_rad_s: float) -> float:
        return -mass_kg * g * lever_m * math.cos(angle_rad)

    return load


def _tendon_load(stiffness_nm_per_rad: float, slack_rad: float) -> LoadFn:
    """An elastic tendon: no torque until ``slack_rad`` is wound in, then a linear spring."""

    def load(t_s: float, angle_rad: float, velocity_rad_s: float) -> float:
        over = angle_rad - slack_rad
        return -stiffness_nm_per_rad * over if over > 0 else 0.0

    return load


def scenario_plants(scenario: str) -> dict[str, DcMotorPlant]:
    """The motors of a rig, by motor name (``m1``, ``m2`` ...).

    ``pick`` and ``dynamic``: the direct-drive arm's M1 and M2 (§4.2.1), M1
    carrying the parallelogram under gravity, M2 a lighter link. The thesis'
    dynamic pick (ch. 5) is driven by the UR-10; the two arm motors are
    emulated for it too so the same recorder and viewer paths are exercised.
    ``serpentine``: the single tendon actuator (§6.2.1) — free until the slack
    is wound in (0.6 rad), then an elastic tendon of 0.4 N·m/rad.
    """
    if scenario in ("pick", "dynamic"):
        return {
            "m1": DcMotorPlant(DcMotorParams(inertia_kgm2=4.0e-4), load=_gravity_load(0.08, 0.05)),
            "m2": DcMotorPlant(DcMotorParams(inertia_kgm2=2.0e-4), load=_gravity_load(0.04, 0.04)),
        }
    if scenario == "serpentine":
        return {"m1": DcMotorPlant(DcMotorParams(), load=_tendon_load(0.4, 0.6))}
    raise PlantError(f"scenario must be one of {', '.join(SCENARIOS)}, got {scenario!r}")
