"""Autonomous grasp of a circular object by the serpentine gripper (thesis Fig. 6.9).

States (§6.2.3): ``close`` ("Close n − n_c": pull the tendon, closing the links
not yet in contact), ``update`` (count one more link in contact, n_c) and
``halt`` (enough links and torque: hold the grasp). A link unlocking upon
contact shows as a sudden drop Δτ of the motor torque (Fig. 6.2, Fig. 6.11).

Guards (data, thesis thresholds as defaults, see :func:`thesis_guards`):

- A0 (eq. 6.2.1): ``Δτ > 0.1 and τ < 0.35`` — a link unlocked: close → update,
  and update → update when a further link unlocks while waiting for torque.
- A1 (eq. 6.2.2): ``n_c > n_f and τ ≥ 0.35`` — update → halt.
- B0 (eq. 6.2.3): ``n_c ≤ n_f`` — update → close (more links needed).
- S0 (not in the thesis): the torque has stayed at the limit for ``stall_s``
  while closing with too few links — close → stall (terminal, hold).

``n_f`` in A1/B0 is the *unrounded* ratio α_nf/α_i of eq. 6.1.4. Then A1 and
B0 are complementary, ``n_c > n_f`` is the strict inequality of eq. 6.1.3
(``n_c α_i > α_nf``), and it holds exactly when n_c reaches the rounded n_f of
Table 6.2 — which is what Fig. 6.11 shows (halt after two drops for n_f = 2,
one drop for n_f = 1). See docs/serpentine.md.

The controller is pure: it consumes samples ``(t [s], motor_angle [rad],
motor_torque [N·m], optional per-link forces [N])`` — torque positive in the
closing direction — and returns a :class:`TendonCommand` and the transition
taken, if any. The same object drives a simulator, an emulator or a motor.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Literal

from twin.fsm import Condition, Event, Guard, MachineError, StateMachine, Transition
from twin.serpentine import (
    INTEGER_TOL,
    RadiusEstimate,
    SerpentineDesign,
    estimate_radius,
    grasp_design,
)

CLOSE_STATE = "close"
UPDATE_STATE = "update"
HALT_STATE = "halt"
STALL_STATE = "stall"

#: Thesis thresholds: eq. 6.2.1 Δτ > 0.1 N·m; eqs. 6.2.1–6.2.2 torque limit 0.35 N·m.
DELTA_TAU_NM = 0.1
TAU_LIMIT_NM = 0.35


@dataclass(frozen=True)
class TendonCommand:
    """What the tendon motor should do: ``close`` (keep pulling) or ``hold``."""

    action: Literal["close", "hold"]


CLOSE = TendonCommand("close")
HOLD = TendonCommand("hold")


@dataclass(frozen=True)
class GraspGuards:
    """The guards of Fig. 6.9 (plus the optional stall guard S0)."""

    a0: Guard
    a1: Guard
    b0: Guard
    s0: Guard | None = None


def thesis_guards(
    n_f: float,
    *,
    delta_tau_nm: float = DELTA_TAU_NM,
    tau_limit_nm: float = TAU_LIMIT_NM,
    stall_s: float | None = 1.0,
) -> GraspGuards:
    """Guards 6.2.1–6.2.3 with the given thresholds (``stall_s=None``: no S0).

    Signals: ``delta_tau`` (N·m, drop below the recent peak), ``tau`` (N·m,
    smoothed motor torque), ``n_c`` (links counted in contact), ``t_at_limit``
    (s the torque has been at or above ``tau_limit_nm``).
    """
    for name, v in (("n_f", n_f), ("delta_tau_nm", delta_tau_nm), ("tau_limit_nm", tau_limit_nm)):
        if not math.isfinite(float(v)):
            raise MachineError(f"{name} must be finite, got {v}")
    if delta_tau_nm <= 0 or tau_limit_nm <= 0:
        raise MachineError(
            f"torque thresholds must be > 0 N·m, got delta_tau={delta_tau_nm}, "
            f"tau_limit={tau_limit_nm}"
        )
    a0 = Guard(
        "A0",
        (Condition("delta_tau", ">", delta_tau_nm), Condition("tau", "<", tau_limit_nm)),
        "6.2.1",
    )
    a1 = Guard("A1", (Condition("n_c", ">", n_f), Condition("tau", ">=", tau_limit_nm)), "6.2.2")
    b0 = Guard("B0", (Condition("n_c", "<=", n_f),), "6.2.3")
    s0 = None
    if stall_s is not None:
        if not math.isfinite(stall_s) or stall_s < 0:
            raise MachineError(f"stall_s must be a finite number >= 0 or None, got {stall_s}")
        s0 = Guard("S0", (Condition("t_at_limit", ">=", stall_s),))
    return GraspGuards(a0=a0, a1=a1, b0=b0, s0=s0)


@dataclass(frozen=True)
class DetectorConfig:
    """How the torque stream is turned into ``tau`` and ``delta_tau``.

    ``smoothing_s``: trailing moving-average window of the torque (0: raw).
    ``peak_window_s``: Δτ is the smoothed torque's drop below its maximum over
    this trailing window (and since the last detected unlock, so one drop is
    counted once). ``refractory_s``: after a detected unlock Δτ is held at 0 for
    this long, while the smoothed torque finishes falling, so one drop is not
    counted twice. ``contact_force_n``: per-link force (N) that counts as contact.
    """

    smoothing_s: float = 0.05
    peak_window_s: float = 0.3
    refractory_s: float = 0.1
    contact_force_n: float = 0.2

    def __post_init__(self) -> None:
        for name in ("smoothing_s", "peak_window_s", "refractory_s", "contact_force_n"):
            v = getattr(self, name)
            if not math.isfinite(v) or v < 0:
                raise MachineError(f"{name} must be a finite number >= 0, got {v}")


@dataclass(frozen=True)
class Unlock:
    """One detected link unlock: detection time, the peak before the drop, n_c after it."""

    t: float
    t_peak: float
    motor_angle_peak: float
    delta_tau: float
    n_c: int


@dataclass(frozen=True)
class LinkContact:
    """First time link ``link`` (0-based) sensed at least the contact force."""

    link: int
    t: float
    motor_angle: float
    force_n: float


@dataclass(frozen=True)
class GraspOutcome:
    """Summary of :meth:`SerpentineGraspController.run`."""

    state: str
    n_c: int
    t_end: float | None
    events: tuple[Event, ...]
    unlocks: tuple[Unlock, ...]
    link_contacts: tuple[LinkContact, ...] = field(default_factory=tuple)

    @property
    def halted(self) -> bool:
        """Whether the grasp terminated in Halt (success per Fig. 6.9)."""
        return self.state == HALT_STATE


class SerpentineGraspController:
    """The Fig. 6.9 machine plus the Δτ detector that feeds it."""

    def __init__(self, guards: GraspGuards, *, detector: DetectorConfig | None = None) -> None:
        self.guards = guards
        self.detector = detector if detector is not None else DetectorConfig()
        transitions = [
            Transition(CLOSE_STATE, UPDATE_STATE, guards.a0),
            Transition(UPDATE_STATE, HALT_STATE, guards.a1),
            Transition(UPDATE_STATE, CLOSE_STATE, guards.b0),
            Transition(UPDATE_STATE, UPDATE_STATE, guards.a0),
        ]
        if guards.s0 is not None:
            transitions.insert(1, Transition(CLOSE_STATE, STALL_STATE, guards.s0))
        self.machine: StateMachine[TendonCommand] = StateMachine(
            states=[CLOSE_STATE, UPDATE_STATE, HALT_STATE, STALL_STATE],
            initial=CLOSE_STATE,
            transitions=transitions,
            commands={CLOSE_STATE: CLOSE, UPDATE_STATE: CLOSE, HALT_STATE: HOLD, STALL_STATE: HOLD},
            terminal=[HALT_STATE, STALL_STATE],
        )
        limits = [c.threshold for c in guards.a1.conditions if c.signal == "tau"]
        #: Torque (N·m) from which ``t_at_limit`` counts: A1's condition on ``tau``.
        self._tau_limit = min(limits) if limits else math.inf
        self.reset()

    @classmethod
    def for_object(
        cls,
        radius_m: float,
        mu: float,
        *,
        palm: bool = True,
        design: SerpentineDesign | None = None,
        detector: DetectorConfig | None = None,
        stall_s: float | None = 1.0,
    ) -> SerpentineGraspController:
        """Controller with thesis guards and n_f from eqs. 6.1.1–6.1.4 (palm per §6.2.3).

        The guards' n_f is the unrounded ratio α_nf/α_i, snapped to the integer
        when within :data:`~twin.serpentine.INTEGER_TOL` of one, so that A1's
        ``n_c > n_f`` first holds at exactly :func:`~twin.serpentine.min_links`.
        """
        g = grasp_design(radius_m, mu, palm=palm, design=design)
        ratio = g.n_f_ratio
        if abs(ratio - round(ratio)) <= INTEGER_TOL * max(1.0, abs(ratio)):
            ratio = float(round(ratio))
        return cls(thesis_guards(ratio, stall_s=stall_s), detector=detector)

    def reset(self) -> None:
        """Back to Close with no history."""
        self.machine.reset()
        self.n_c = 0
        self.unlocks: list[Unlock] = []
        self.link_contacts: list[LinkContact] = []
        self.last_values: dict[str, float] = {}
        self._smooth: deque[tuple[float, float]] = deque()
        self._smooth_sum = 0.0
        self._peaks: deque[tuple[float, float, float]] = deque()  # (t, tau, angle), tau decreasing
        self._t_last: float | None = None
        self._t_limit: float | None = None
        self._touched: set[int] = set()

    @property
    def state(self) -> str:
        """Current state name."""
        return self.machine.state

    @property
    def done(self) -> bool:
        """Whether the machine reached Halt or Stall."""
        return self.machine.done

    @property
    def events(self) -> list[Event]:
        """Transitions taken so far (time-stamped, with the values the guard saw)."""
        return self.machine.events

    def _smoothed(self, t: float, tau: float) -> float:
        self._smooth.append((t, tau))
        self._smooth_sum += tau
        while self._smooth and self._smooth[0][0] < t - self.detector.smoothing_s:
            self._smooth_sum -= self._smooth.popleft()[1]
        return self._smooth_sum / len(self._smooth)

    def _drop(self, t: float, tau: float, angle: float) -> float:
        if self.unlocks and t - self.unlocks[-1].t < self.detector.refractory_s:
            self._peaks.clear()
        while self._peaks and self._peaks[-1][1] <= tau:
            self._peaks.pop()
        self._peaks.append((t, tau, angle))
        while self._peaks[0][0] < t - self.detector.peak_window_s:
            self._peaks.popleft()
        return self._peaks[0][1] - tau

    def step(
        self,
        t: float,
        motor_angle: float,
        motor_torque: float,
        link_forces: Sequence[float] | None = None,
    ) -> tuple[TendonCommand, Event | None]:
        """Feed one sample (s, rad, N·m, [N per link]); return (command, transition or None)."""
        t, angle, raw = float(t), float(motor_angle), float(motor_torque)
        if not (math.isfinite(t) and math.isfinite(angle) and math.isfinite(raw)):
            raise MachineError(
                f"sample must be finite, got t={t}, motor_angle={angle}, motor_torque={raw}"
            )
        if self._t_last is not None and t < self._t_last:
            raise MachineError(f"samples must be in time order: got t={t} after t={self._t_last}")
        self._t_last = t
        tau = self._smoothed(t, raw)
        delta = self._drop(t, tau, angle)
        if tau >= self._tau_limit:
            self._t_limit = t if self._t_limit is None else self._t_limit
        else:
            self._t_limit = None
        n_touch = self._links(t, angle, link_forces)
        values = {
            "tau": tau,
            "tau_raw": raw,
            "delta_tau": delta,
            "n_c": float(self.n_c),
            "n_touch": float(n_touch),
            "t_at_limit": 0.0 if self._t_limit is None else t - self._t_limit,
        }
        self.last_values = values
        # the machine's own t_state (StateMachine.step_owned: no copy of the values)
        machine = self.machine
        t_enter = machine._t_enter
        if t_enter is not None:
            values["t_state"] = t - t_enter
        command, event = machine.step_owned(t, values, t_enter)
        if event is not None and event.guard == self.guards.a0.name:
            self.n_c += 1
            t_peak, _, angle_peak = self._peaks[0]
            self.unlocks.append(Unlock(t, t_peak, angle_peak, delta, self.n_c))
        return command, event

    def _links(self, t: float, angle: float, forces: Sequence[float] | None) -> int:
        if forces is None:
            return len(self._touched)
        # the common sample: every force finite (their sum is) and none at the contact
        # level; then nothing below would change or raise (a huge sum that overflows
        # takes the loop, which checks each force)
        if math.isfinite(sum(forces)) and max(forces, default=0.0) < self.detector.contact_force_n:
            return len(self._touched)
        for i, f in enumerate(forces):
            fv = float(f)
            if not math.isfinite(fv):
                raise MachineError(f"link force {i} must be finite, got {f}")
            if fv >= self.detector.contact_force_n and i not in self._touched:
                self._touched.add(i)
                self.link_contacts.append(LinkContact(i, t, angle, fv))
        return len(self._touched)

    def run(
        self,
        samples: Iterable[tuple[float, float, float]],
        *,
        link_forces: Iterable[Sequence[float]] | None = None,
        stop_at_terminal: bool = True,
    ) -> GraspOutcome:
        """Feed ``(t, motor_angle, motor_torque)`` samples (and per-link forces) in order."""
        forces_it = iter(link_forces) if link_forces is not None else None
        t_end: float | None = None
        for t, angle, tau in samples:
            forces = next(forces_it, None) if forces_it is not None else None
            self.step(t, angle, tau, forces)
            if self.done and t_end is None:
                t_end = self.events[-1].t
                if stop_at_terminal:
                    break
        return GraspOutcome(
            state=self.state,
            n_c=self.n_c,
            t_end=t_end,
            events=tuple(self.events),
            unlocks=tuple(self.unlocks),
            link_contacts=tuple(self.link_contacts),
        )

    def estimate_radius(
        self,
        *,
        design: SerpentineDesign | None = None,
        source: Literal["unlocks", "links"] = "unlocks",
        link_per_motor: float = 1.0,
    ) -> RadiusEstimate:
        """R_O by eq. 6.1.5 from the motor angles at unlock peaks (or first link contacts)."""
        dsg = design if design is not None else SerpentineDesign()
        if source == "unlocks":
            angles = [u.motor_angle_peak for u in self.unlocks]
        elif source == "links":
            angles = [c.motor_angle for c in sorted(self.link_contacts, key=lambda c: c.t)]
        else:
            raise MachineError(f"source must be 'unlocks' or 'links', got {source!r}")
        return estimate_radius(
            angles, rg_m=dsg.rg_m, link_m=dsg.link_m, link_per_motor=link_per_motor
        )

    def describe(self) -> list[str]:
        """One line per transition (for docs and the viewer)."""
        return self.machine.describe()
