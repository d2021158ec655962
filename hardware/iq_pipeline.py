"""Request/reply bookkeeping of a pipelined IQUART poll, without any I/O.

:class:`PollPipeline` decides which gets to write (keeping ``window`` in
flight, optionally paced at ``rate_hz`` passes a second), matches the replies
fed to it and assembles them into :class:`IqSample` values. The driver
(:mod:`hardware.iq_driver`) owns the port, the thread and the delivery.

Matching rules — why no corrupted or misattributed value can come out:

* the parser drops everything that fails the CRC (:class:`hardware.iquart.FrameParser`);
* a frame counts only if it is a *reply* from this module id, answers an
  outstanding request of the same entry and carries that entry's data size
  (else ``unexpected``);
* modules answer in order, so requests before the one answered were not
  answered and never will be (``lost_replies``); their pass is delivered with
  ``None`` there and ``complete=False``;
* when nothing answers for the reply timeout, everything in flight is given
  up and nothing is asked for one more timeout: what still arrives then
  (``late_replies``) answers a request given up on and is discarded, so it
  cannot pass for the answer to a newer request of the same entry.

One pass goes out in one write: a pass starts only when the window has room
for all its gets (with ``window`` < the polled fields, as many as fit). A pass
split across writes — its ``time`` get sent, the rest only after replies freed
the window — mixes instants when the host is held up in between: measured in
the emulated pick under a 150 ms stall, an angle 85 ms newer than its sample's
``system_control.time`` (0.025 rad off).
"""

from __future__ import annotations

import math
from collections import deque
from concurrent.futures import Future
from dataclasses import dataclass, field
from types import MappingProxyType

from hardware import iquart as iq

#: Polled fields and the client entries they read.
FIELDS: MappingProxyType[str, str] = MappingProxyType(
    {
        "time": "system_control.time",
        "angle": "multi_turn_angle_control.obs_angular_displacement",
        "velocity": "multi_turn_angle_control.obs_angular_velocity",
        "torque": "brushless_drive.est_motor_torque",
        "current": "brushless_drive.est_motor_amps",
    }
)
DEFAULT_POLL: tuple[str, ...] = ("time", "angle", "velocity", "torque", "current")
COUNTERS: tuple[str, ...] = (
    "requests",
    "replies",
    "lost_replies",
    "late_replies",
    "unexpected",
    "samples",
    "partial_samples",
)


@dataclass(frozen=True)
class IqSample:
    """One poll pass of motor ``motor``.

    ``host_time_ns``: ``time.monotonic_ns()`` when its last reply arrived;
    ``sent_ns``: when its first request was written. ``device_time_s``: the
    module's ``system_control.time`` (s) if polled. Angle (rad), velocity
    (rad/s), torque (N·m, the module's estimate) and current (A) are ``None``
    when not polled or lost; ``complete`` is True when every polled value came.
    """

    motor: str
    seq: int
    host_time_ns: int
    sent_ns: int
    device_time_s: float | None
    angle_rad: float | None
    velocity_rad_s: float | None
    torque_nm: float | None
    current_a: float | None
    complete: bool


@dataclass
class _Pass:
    seq: int
    sent_ns: int
    values: dict[str, float] = field(default_factory=dict)
    last_rx_ns: int = 0
    pending: int = 0
    sent_all: bool = False


@dataclass
class _Req:
    entry: iq.Entry
    sent_ns: int
    pass_: _Pass | None
    field: str
    future: Future[float | int | None] | None = None


def check_poll(poll: tuple[str, ...]) -> tuple[str, ...]:
    """``poll`` if it names distinct fields of :data:`FIELDS`, else :class:`IquartError`."""
    if not poll or any(f not in FIELDS for f in poll) or len(set(poll)) != len(poll):
        raise iq.IquartError(
            f"poll must be distinct fields among {', '.join(FIELDS)}, got {poll!r}"
        )
    return tuple(poll)


class PollPipeline:
    """Which gets to send and what the replies mean (module docstring); no I/O."""

    def __init__(
        self,
        *,
        name: str,
        module_id: int,
        poll: tuple[str, ...],
        window: int,
        rate_hz: float | None,
        reply_timeout_ns: int,
    ) -> None:
        self.name = name
        self.module_id = module_id
        self.poll = check_poll(poll)
        self.window = window
        self.rate_hz = rate_hz
        self.reply_timeout_ns = reply_timeout_ns
        self.entries = tuple(iq.entry(FIELDS[f]) for f in self.poll)
        self._frames = tuple(iq.get_frame(e, module_id=module_id) for e in self.entries)
        longest = max(e.size for e in iq.ENTRIES.values())  # any entry request() may ask
        self.parser = iq.FrameParser(max_payload=2 + longest)
        self.counts = dict.fromkeys(COUNTERS, 0)
        self.last_valid_ns = 0
        self._outstanding: deque[_Req] = deque()
        self._extra: deque[_Req] = deque()
        self._pass: _Pass | None = None
        self._idx = 0
        self._seq = 0
        self._next_pass_ns = 0
        self._drain_until_ns = 0

    def add_request(self, entry: iq.Entry, future: Future[float | int | None]) -> None:
        """Queue one extra get of ``entry``; ``future`` gets its value (thread-safe)."""
        self._extra.append(_Req(entry, 0, None, "", future))

    def frames(self, now: int) -> bytes:
        """The gets to write now (may be empty)."""
        if now < self._drain_until_ns:
            return b""
        out: list[bytes] = []
        outstanding = self._outstanding
        while self._extra and len(outstanding) < self.window:
            r = self._extra.popleft()
            r.sent_ns = now
            outstanding.append(r)
            out.append(iq.get_frame(r.entry, module_id=self.module_id))
        while len(outstanding) < self.window:
            p = self._pass
            if p is None:
                if self.window - len(outstanding) < min(len(self.entries), self.window):
                    break  # a pass goes out in one write, or its values are not one instant
                if self.rate_hz is not None:
                    if now < self._next_pass_ns:
                        break
                    period = int(1e9 / self.rate_hz)
                    self._next_pass_ns = max(self._next_pass_ns, now - period) + period
                p = self._pass = _Pass(self._seq, now)
                self._seq += 1
                self._idx = 0
            k = self._idx
            outstanding.append(_Req(self.entries[k], now, p, self.poll[k]))
            p.pending += 1
            out.append(self._frames[k])
            self._idx += 1
            if self._idx == len(self.entries):
                p.sent_all = True
                self._pass = None
        self.counts["requests"] += len(out)
        return b"".join(out)

    def wait_ns(self, now: int) -> int:
        """How long the driver may wait for input before calling :meth:`frames` again."""
        if now < self._drain_until_ns:
            return self._drain_until_ns - now
        if self._outstanding:
            return self._outstanding[0].sent_ns + self.reply_timeout_ns - now
        if self.rate_hz is not None and self._pass is None:
            return self._next_pass_ns - now
        return 50_000_000

    def feed(self, data: bytes, rx: int) -> list[IqSample]:
        """Received bytes (at ``rx``, monotonic ns) -> the samples they complete."""
        out: list[IqSample] = []
        for msg in self.parser.feed(data):
            self._on_message(msg, rx, out)
        return out

    def check_timeout(self, now: int) -> list[IqSample]:
        """Give up on everything in flight if the oldest request is older than the timeout."""
        out: list[IqSample] = []
        if self._outstanding and now - self._outstanding[0].sent_ns > self.reply_timeout_ns:
            self._drain_until_ns = now + self.reply_timeout_ns
            self.fail_all(now, out)
        return out

    def fail_all(self, now: int, out: list[IqSample]) -> None:
        """Count everything in flight lost (port failed); partial passes go to ``out``."""
        while self._outstanding:
            self._resolve(self._outstanding.popleft(), None, now, out)
        while self._extra:
            r = self._extra.popleft()
            if r.future is not None:
                r.future.set_exception(ConnectionError("not sent"))
        if self._pass is not None:  # a pass cut short: what came is still delivered
            p, self._pass = self._pass, None
            p.sent_all = True
            if p.pending == 0:
                self._emit(p, out)

    def restart(self) -> None:
        """Forget buffered bytes and the drain (after the port was reopened)."""
        self.parser.reset()
        self._drain_until_ns = 0

    def abandon(self) -> None:
        """Drop what is in flight without counting it (the driver is closing)."""
        self._outstanding.clear()
        self._pass = None

    def _on_message(self, msg: iq.Message, rx: int, out: list[IqSample]) -> None:
        n = self.counts
        if msg.access != iq.REPLY or msg.obj_id != self.module_id:
            n["unexpected"] += 1
            return
        if rx < self._drain_until_ns:
            n["late_replies"] += 1
            return
        outstanding = self._outstanding
        k = next((j for j, r in enumerate(outstanding) if r.entry.key == msg.key), -1)
        if k < 0:
            n["unexpected"] += 1
            return
        try:
            value = iq.unpack_value(outstanding[k].entry, msg.data)
        except iq.IquartError:
            n["unexpected"] += 1
            return
        if isinstance(value, float) and not math.isfinite(value):
            n["unexpected"] += 1
            return
        for _ in range(k):
            self._resolve(outstanding.popleft(), None, rx, out)
        self._resolve(outstanding.popleft(), value, rx, out)
        self.last_valid_ns = rx

    def _resolve(self, r: _Req, value: float | int | None, rx: int, out: list[IqSample]) -> None:
        if r.future is not None:
            if value is None and r.entry.fmt:
                r.future.set_exception(TimeoutError("no reply"))
            else:
                r.future.set_result(value)
        self.counts["lost_replies" if value is None else "replies"] += 1
        p = r.pass_
        if p is None:
            return
        if value is not None:
            p.values[r.field] = float(value)
            p.last_rx_ns = rx
        p.pending -= 1
        if p.pending == 0 and p.sent_all:
            self._emit(p, out)

    def _emit(self, p: _Pass, out: list[IqSample]) -> None:
        v = p.values
        if not v:
            return
        complete = len(v) == len(self.poll)
        out.append(
            IqSample(
                motor=self.name,
                seq=p.seq,
                host_time_ns=p.last_rx_ns,
                sent_ns=p.sent_ns,
                device_time_s=v.get("time"),
                angle_rad=v.get("angle"),
                velocity_rad_s=v.get("velocity"),
                torque_nm=v.get("torque"),
                current_a=v.get("current"),
                complete=complete,
            )
        )
        self.counts["samples"] += 1
        if not complete:
            self.counts["partial_samples"] += 1
