"""Samples, commands and the guarded machine shared by the arm's pick and place (§4.2.1).

:mod:`twin.pick_fsm` builds the pick (Fig. 4.8) and place (Fig. 4.11) machines
on :class:`ArmMachine` and re-exports everything here. A machine consumes
:class:`ArmSample` s ``(t, θ_M1, θ_M2, τ_M1, τ_M2)`` (s, rad, N·m) and returns
the :class:`ArmCommand` of its current state; the signals its guards read are
listed in :mod:`twin.pick_fsm`.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from math import isfinite
from typing import Literal

from numpy.typing import ArrayLike

from twin.arm import ArmGeometry, regrasp_rates
from twin.fsm import (
    Condition,
    Event,
    Guard,
    Holds,
    MachineError,
    StateMachine,
    Transition,
    compile_guard,
)

MotorMode = Literal["angle", "velocity", "volts"]


def check_finite(name: str, value: object) -> float:
    """``value`` as a finite float, else :class:`MachineError` naming ``name``."""
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise MachineError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(v):
        raise MachineError(f"{name} must be finite, got {v}")
    return v


_SAMPLE_FIELDS = ("t", "theta_m1", "theta_m2", "tau_m1", "tau_m2")


@dataclass(frozen=True, init=False)
class ArmSample:
    """One sample of the arm: time (s), motor angles (rad), sensed motor torques (N·m).

    Every field is stored as a finite ``float``; anything else raises
    :class:`MachineError` naming the first bad field.
    """

    t: float
    theta_m1: float
    theta_m2: float
    tau_m1: float
    tau_m2: float

    def __init__(
        self, t: float, theta_m1: float, theta_m2: float, tau_m1: float, tau_m2: float
    ) -> None:
        # Hot path (one sample per machine step): convert and check all five at
        # once; on any failure redo it field by field for the error message.
        try:
            a, b, c, d, e = float(t), float(theta_m1), float(theta_m2), float(tau_m1), float(tau_m2)
        except Exception:  # the per-field path below raises the right error
            a = math.nan
        if not (isfinite(a) and isfinite(b) and isfinite(c) and isfinite(d) and isfinite(e)):
            raw = (t, theta_m1, theta_m2, tau_m1, tau_m2)
            a, b, c, d, e = (
                check_finite(f"sample {n}", v) for n, v in zip(_SAMPLE_FIELDS, raw, strict=True)
            )
        # Frozen: write the instance dict directly (what object.__setattr__ amounts to).
        fields = self.__dict__
        fields["t"] = a
        fields["theta_m1"] = b
        fields["theta_m2"] = c
        fields["tau_m1"] = d
        fields["tau_m2"] = e

    def __post_init__(self) -> None:
        """The same checks for dataclass subclasses, whose generated ``__init__`` calls this."""
        for name in _SAMPLE_FIELDS:
            object.__setattr__(self, name, check_finite(f"sample {name}", getattr(self, name)))

    @classmethod
    def from_row(cls, row: Iterable[float]) -> ArmSample:
        """From a row ``(t, θ_M1, θ_M2, τ_M1, τ_M2)``."""
        values = list(row) if isinstance(row, Iterable) else [row]
        if len(values) != 5:
            raise MachineError(
                f"a sample is (t, theta_m1, theta_m2, tau_m1, tau_m2), got {len(values)} values"
            )
        return cls(*values)


@dataclass(frozen=True)
class MotorCommand:
    """One motor's set-point: ``angle`` (rad), ``velocity`` (rad/s) or ``volts`` (V)."""

    mode: MotorMode
    value: float

    def __post_init__(self) -> None:
        if self.mode not in ("angle", "velocity", "volts"):
            raise MachineError(f"motor mode must be angle, velocity or volts, got {self.mode!r}")
        object.__setattr__(self, "value", check_finite("motor command value", self.value))


@dataclass(frozen=True)
class ArmCommand:
    """Set-points for M1 and M2 while in a state; ``label`` names the action."""

    m1: MotorCommand
    m2: MotorCommand
    label: str = ""

    @classmethod
    def velocity(cls, m1_rad_s: float, m2_rad_s: float, *, label: str = "") -> ArmCommand:
        """Both motors in velocity mode (rad/s)."""
        return cls(MotorCommand("velocity", m1_rad_s), MotorCommand("velocity", m2_rad_s), label)


#: Default rates (rad/s): estimates for quasistatic operation, not thesis values.
REGRASP_RAD_S = 0.4
TIP_RAD_S = 0.3
LIFT_RAD_S = 0.3

_REGRASP_CCW = ArmCommand.velocity(0.0, REGRASP_RAD_S, label="regrasp CCW")
_REGRASP_CW = ArmCommand.velocity(0.0, -REGRASP_RAD_S, label="regrasp CW")
_TIP_CCW = ArmCommand.velocity(TIP_RAD_S, TIP_RAD_S, label="tip CCW")
_TIP_CW = ArmCommand.velocity(-TIP_RAD_S, -TIP_RAD_S, label="tip CW")
_LIFT = ArmCommand.velocity(LIFT_RAD_S, 0.0, label="lift")
_LOWER = ArmCommand.velocity(-LIFT_RAD_S, 0.0, label="lower")
_HOLD = ArmCommand.velocity(0.0, 0.0, label="hold")


@dataclass(frozen=True)
class ArmActions:
    """The command of each kind of state (§4.2.1's four, their reverses, and hold).

    Defaults equal ``ArmActions.for_arm(ArmGeometry())``: regrasp = M2 alone
    (exact rotation about finger 0 on the hinge), tip = both motors at the same
    rate, lift = M1 alone.
    """

    regrasp_ccw: ArmCommand = _REGRASP_CCW
    regrasp_cw: ArmCommand = _REGRASP_CW
    tip_ccw: ArmCommand = _TIP_CCW
    tip_cw: ArmCommand = _TIP_CW
    lift: ArmCommand = _LIFT
    lower: ArmCommand = _LOWER
    hold: ArmCommand = _HOLD

    @classmethod
    def for_arm(
        cls,
        geometry: ArmGeometry,
        *,
        theta: ArrayLike = (0.0, 0.0),
        finger: int = 0,
        regrasp_rad_s: float = REGRASP_RAD_S,
        tip_rad_s: float = TIP_RAD_S,
        lift_rad_s: float = LIFT_RAD_S,
    ) -> ArmActions:
        """Commands for ``geometry``: regrasp rates about ``finger`` evaluated at ``theta``.

        The regrasp pair comes from :func:`twin.arm.regrasp_rates`; it is exact
        at every configuration when the finger is on the hinge, otherwise only
        near ``theta`` (the pivot finger then slips slowly).
        """
        v = ArmCommand.velocity
        ccw = regrasp_rates(geometry, theta, finger=finger, omega=regrasp_rad_s).as_tuple()
        cw = regrasp_rates(geometry, theta, finger=finger, omega=-regrasp_rad_s).as_tuple()
        up = (lift_rad_s, 0.0) if geometry.lift_index == 0 else (0.0, lift_rad_s)
        return cls(
            v(*ccw, label="regrasp CCW"),
            v(*cw, label="regrasp CW"),
            v(tip_rad_s, tip_rad_s, label="tip CCW"),
            v(-tip_rad_s, -tip_rad_s, label="tip CW"),
            v(*up, label="lift"),
            v(-up[0] + 0.0, -up[1] + 0.0, label="lower"),
            v(0.0, 0.0, label="hold"),
        )


class ArmMachine:
    """A :class:`StateMachine` fed :class:`ArmSample` s, with dwell and arming added to guards.

    ``edges`` are ``(source, target, guard, gated)``: a gated edge also needs
    ``t_state >= dwell`` and, if its state has an arming guard, ``armed``.
    ``mean_window`` (samples, optional; not in the thesis) adds the signals
    ``tau_m1_mean``, ``tau_m2_mean`` and ``tau_excess_mean``: the mean of the
    last ``mean_window`` readings taken in the current state (fewer just after
    entry; give such guards a dwell of at least the window). Uniform per-sample
    noise of ±e shrinks to a standard deviation of e/√(3N) in the mean of N.
    """

    def __init__(
        self,
        *,
        states: Sequence[str],
        initial: str,
        edges: Sequence[tuple[str, str, Guard, bool]],
        commands: Mapping[str, ArmCommand],
        terminal: Sequence[str],
        tau_no_load_nm: float,
        default_dwell_s: float,
        dwell_s: Mapping[str, float],
        arming: Mapping[str, Guard],
        retry_edge: tuple[str, str] | None = None,
        mean_window: int | None = None,
    ) -> None:
        if mean_window is not None and (
            isinstance(mean_window, bool) or not isinstance(mean_window, int) or mean_window < 1
        ):
            raise MachineError(f"mean_window must be an int >= 1 samples, got {mean_window!r}")
        self._mean_window = mean_window
        known = set(states)
        for what, mapping in (("dwell_s", dwell_s), ("arming", arming)):
            unknown = sorted(set(mapping) - known)
            if unknown:
                raise MachineError(f"{what} names unknown states {unknown}; states are {states}")
        for guard in [e[2] for e in edges] + list(arming.values()):
            if not isinstance(guard, Guard):
                raise MachineError(f"guards must be twin.fsm.Guard, got {guard!r}")
        self._tau_no_load = check_finite("tau_no_load_nm", tau_no_load_nm)
        dwell = {s: check_finite(f"dwell of {s}", dwell_s.get(s, default_dwell_s)) for s in states}
        if any(v < 0 for v in dwell.values()):
            raise MachineError(f"dwell times must be >= 0 s, got {dwell}")
        self._arming = dict(arming)
        self._arming_holds: dict[str, Holds] = {
            s: compile_guard(g, floats=True) for s, g in self._arming.items()
        }
        transitions = []
        for source, target, guard, gated in edges:
            # Safety exits (gated False) ignore dwell and arming.
            extra: list[Condition] = []
            if gated and dwell[source] > 0.0:
                extra.append(Condition("t_state", ">=", dwell[source]))
            if gated and source in self._arming:
                extra.append(Condition("armed", ">=", 1.0))
            augmented = Guard(guard.name, guard.conditions + tuple(extra), guard.equation)
            transitions.append(Transition(source, target, augmented))
        self._sm: StateMachine[ArmCommand] = StateMachine(
            states=states,
            initial=initial,
            transitions=transitions,
            commands=commands,
            terminal=terminal,
        )
        self._retry_edge = retry_edge
        self.reset()

    def reset(self) -> None:
        """Back to the initial state with no history."""
        self._sm.reset()
        self._t_last: float | None = None
        self._t_enter = 0.0
        self._theta_enter = (0.0, 0.0)
        self._armed = False
        self._retries = 0
        self._retries_f = 0.0
        # The torque readings of the mean window, one deque per motor (summed by
        # the builtin sum straight from the deque, in the order read).
        self._recent1: deque[float] = deque(maxlen=self._mean_window or 1)
        self._recent2: deque[float] = deque(maxlen=self._mean_window or 1)
        self.last_values: dict[str, float] = {}

    @property
    def states(self) -> tuple[str, ...]:
        """Every state, in order."""
        return tuple(self._sm.states)

    @property
    def state(self) -> str:
        """The current state."""
        return self._sm.state

    @property
    def events(self) -> tuple[Event, ...]:
        """Transitions taken so far, oldest first."""
        return tuple(self._sm.events)

    @property
    def done(self) -> bool:
        """Whether a terminal state has been reached."""
        return self._sm.done

    @property
    def command(self) -> ArmCommand:
        """The command of the current state."""
        return self._sm.commands[self._sm.state]

    @property
    def commands(self) -> Mapping[str, ArmCommand]:
        """The command of every state."""
        return dict(self._sm.commands)

    @property
    def transitions(self) -> tuple[Transition, ...]:
        """The edges with their full guards (including dwell and arming conditions)."""
        return self._sm.transitions

    def describe(self) -> list[str]:
        """One line per transition."""
        return self._sm.describe()

    def step(self, sample: ArmSample | Iterable[float]) -> tuple[ArmCommand, Event | None]:
        """Feed one sample; return (command to follow now, transition taken or None)."""
        s = sample if isinstance(sample, ArmSample) else ArmSample.from_row(sample)
        t = s.t
        th1, th2, tau1, tau2 = s.theta_m1, s.theta_m2, s.tau_m1, s.tau_m2
        if self._t_last is None:
            self._t_enter = t
            self._theta_enter = (th1, th2)
        elif t < self._t_last:
            raise MachineError(f"samples must be in time order: got t={t} after t={self._t_last}")
        self._t_last = t
        e1, e2 = self._theta_enter
        d1 = th1 - e1
        d2 = th2 - e2
        a1 = abs(d1)
        a2 = abs(d2)
        tau_sum = tau1 + tau2
        # Every value is an exact float (the fast path of StateMachine.step_owned).
        values = {
            "t": t,
            "theta_m1": th1,
            "theta_m2": th2,
            "tau_m1": tau1,
            "tau_m2": tau2,
            "tau_sum": tau_sum,
            "tau_excess": tau_sum - self._tau_no_load,
            "t_state": t - self._t_enter,
            "dtheta_m1": d1,
            "dtheta_m2": d2,
            "travel": a2 if a2 > a1 else a1,  # max(a1, a2), as max() picks
            "retries": self._retries_f,
        }
        if self._mean_window is not None:
            self._add_means(values, s)
        sm = self._sm
        arming = self._arming_holds.get(sm.state)
        if arming is not None and not self._armed and arming(values):
            self._armed = True
        values["armed"] = 1.0 if (arming is None or self._armed) else 0.0
        self.last_values = values
        command, event = sm.step_owned(t, values, self._t_enter)
        if event is not None:
            self._t_enter = t
            self._theta_enter = (th1, th2)
            self._armed = False
            self._recent1.clear()
            self._recent2.clear()
            if (event.source, event.target) == self._retry_edge:
                self._retries += 1
                self._retries_f = float(self._retries)
        return command, event

    def _add_means(self, values: dict[str, float], s: ArmSample) -> None:
        """The windowed means of the torque readings since the state was entered."""
        r1, r2 = self._recent1, self._recent2
        r1.append(s.tau_m1)
        r2.append(s.tau_m2)
        n = len(r1)
        m1 = sum(r1) / n
        m2 = sum(r2) / n
        values["tau_m1_mean"] = m1
        values["tau_m2_mean"] = m2
        values["tau_excess_mean"] = m1 + m2 - self._tau_no_load

    def run(self, samples: Sequence[ArmSample | Sequence[float]]) -> tuple[Event, ...]:
        """Feed samples until done or exhausted; return the events."""
        for sample in samples:
            self.step(sample)
            if self.done:
                break
        return self.events
