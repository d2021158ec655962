"""The studio's timeline: one clock for every layer and plot.

``Timeline`` is pure state (testable without a browser); ``TimelineGui``
binds it to viser GUI parts (viser has no timeline widget): a time slider, play
and pause, step back/forward, speed, loop, and a jump-to-event dropdown.

Every listener receives the absolute time and must draw the state *at* that
time from the data alone, so scrubbing back and forth is exact.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass

from twin.errors import TwinInputError
from twin.realtime import GC_FREEZE

Listener = Callable[[float], None]


@dataclass(frozen=True)
class Marker:
    """A named instant on the timeline (a state-machine event)."""

    t: float
    label: str


class Timeline:
    """Playback state over ``[t_start, t_end]`` seconds."""

    def __init__(
        self, t_start: float, t_end: float, *, step_s: float = 0.01, markers: Sequence[Marker] = ()
    ) -> None:
        if not (t_end >= t_start):
            raise TwinInputError(f"timeline needs t_end >= t_start, got [{t_start}, {t_end}]")
        if step_s <= 0:
            raise TwinInputError(f"timeline step must be > 0, got {step_s}")
        self.t_start, self.t_end, self.step_s = float(t_start), float(t_end), float(step_s)
        self.markers = sorted(markers, key=lambda m: m.t)
        self.t = self.t_start
        self.playing = False
        self.speed = 1.0
        self.loop = True
        self._listeners: list[Listener] = []

    def on_change(self, listener: Listener) -> None:
        """Call ``listener(t)`` whenever the time changes."""
        self._listeners.append(listener)

    def seek(self, t: float) -> float:
        """Jump to ``t`` (clamped to the range); notify listeners; return the new time."""
        self.t = min(max(float(t), self.t_start), self.t_end)
        for fn in self._listeners:
            fn(self.t)
        return self.t

    def step(self, n: int = 1) -> float:
        """Move ``n`` steps (negative: back)."""
        return self.seek(self.t + n * self.step_s)

    def ahead(self, wall_dt: float) -> float:
        """The time playback reaches after ``wall_dt`` seconds of wall time at the current
        speed (wrapping round when looping, else stopping at the end); changes nothing."""
        t = self.t + wall_dt * self.speed
        if t > self.t_end:
            if self.loop and self.t_end > self.t_start:
                return self.t_start + (t - self.t_end) % (self.t_end - self.t_start)
            return self.t_end
        return t

    def advance(self, wall_dt: float) -> float:
        """Advance by ``wall_dt`` seconds of wall time at the current speed (when playing)."""
        if not self.playing:
            return self.t
        looping = self.loop and self.t_end > self.t_start
        if self.t + wall_dt * self.speed > self.t_end and not looping:
            self.playing = False
        return self.seek(self.ahead(wall_dt))

    def next_marker(self, after: float | None = None) -> Marker | None:
        """The first marker strictly after ``after`` (default: now)."""
        ref = self.t if after is None else after
        return next((m for m in self.markers if m.t > ref + 1e-12), None)

    def prev_marker(self, before: float | None = None) -> Marker | None:
        """The last marker strictly before ``before`` (default: now)."""
        ref = self.t if before is None else before
        return next((m for m in reversed(self.markers) if m.t < ref - 1e-12), None)

    def reset(
        self,
        t_start: float,
        t_end: float,
        *,
        step_s: float | None = None,
        markers: Sequence[Marker] = (),
    ) -> None:
        """New range and markers (another trial); stops playback and seeks to the start."""
        if not (t_end >= t_start):
            raise TwinInputError(f"timeline needs t_end >= t_start, got [{t_start}, {t_end}]")
        if step_s is not None:
            if step_s <= 0:
                raise TwinInputError(f"timeline step must be > 0, got {step_s}")
            self.step_s = float(step_s)
        self.t_start, self.t_end = float(t_start), float(t_end)
        self.markers = sorted(markers, key=lambda m: m.t)
        self.playing = False
        self.seek(self.t_start)


#: A played frame is *late* when its update finishes more than this after its deadline (s):
#: half a 60 Hz period (docs/studio.md, "Playback and late frames").
LATE_S = 0.008


@dataclass
class PlaybackStats:
    """Counts of a playback: deadline slots elapsed, frames drawn, late frames, skipped slots.

    A *skipped* slot is one whose deadline passed while an earlier frame was still
    drawing (or the thread was not scheduled): the loop jumps to the current slot
    instead of queueing the missed frames. ``missed = late + skipped`` slots did
    not get an on-time frame.
    """

    slots: int = 0
    frames: int = 0
    late: int = 0
    skipped: int = 0

    @property
    def missed(self) -> int:
        """Slots without an on-time frame."""
        return self.late + self.skipped

    @property
    def late_percent(self) -> float:
        """``missed`` as a percentage of the slots (0 when none elapsed)."""
        return 100.0 * self.missed / self.slots if self.slots else 0.0


class FrameScheduler:
    """Deadline slots at ``fps`` on a monotonic clock, never falling behind.

    Slot k of a playback started at ``t0`` has the deadline ``t0 + k / fps``.
    :meth:`begin` picks the latest slot whose deadline has come (counting the
    ones jumped over as skipped), :meth:`end` tells whether the frame finished
    within ``late_s`` of that deadline, and :meth:`delay` is how long to wait for
    the next slot. The deadlines are fixed by ``t0``: a slow frame delays no later
    deadline, and no backlog of frames is ever drawn.
    """

    def __init__(self, fps: float, *, late_s: float = LATE_S) -> None:
        if not fps > 0:
            raise TwinInputError(f"playback fps must be > 0, got {fps}")
        self.period = 1.0 / fps
        self.late_s = late_s
        self.stats = PlaybackStats()
        self.t0: float | None = None
        self._next = 0
        self.deadline = 0.0

    @property
    def running(self) -> bool:
        """Whether a playback is anchored (:meth:`start` without :meth:`stop`)."""
        return self.t0 is not None

    def start(self, now: float) -> None:
        """Anchor slot 0 at ``now``."""
        self.t0, self._next, self.deadline = now, 0, now

    def stop(self) -> None:
        """End the playback (counts are kept)."""
        self.t0 = None

    def delay(self, now: float) -> float:
        """Seconds until the next slot's deadline (0 if it has come, or is less than a
        microsecond away, or nothing is anchored)."""
        if self.t0 is None:
            return 0.0
        wait = self.t0 + self._next * self.period - now
        return wait if wait > 1e-6 else 0.0  # under a microsecond: due

    def begin(self, now: float) -> float:
        """Start the frame of the current slot at ``now``; returns its deadline."""
        if self.t0 is None:
            self.start(now)
        assert self.t0 is not None
        k = max(self._next, int((now - self.t0) / self.period + 1e-9))
        self.stats.skipped += k - self._next
        self.stats.slots += k - self._next + 1
        self.stats.frames += 1
        self._next = k + 1
        self.deadline = self.t0 + k * self.period
        return self.deadline

    def end(self, done: float) -> bool:
        """The frame begun last finished at ``done``; returns whether it was late."""
        late = done > self.deadline + self.late_s
        self.stats.late += late
        return late


#: Step buttons: first, back, forward, last, previous event, next event.
STEP_BUTTONS = ("|◀", "◀", "▶", "▶|", "⇤ event", "event ⇥")
SPEEDS = ("0.1", "0.25", "0.5", "1", "2", "4")
NO_EVENTS = "(no events)"


#: Idle work (one unit of a few ms) starts only this long before the next deadline (s).
IDLE_MIN_S = 0.010


class PlaybackLoop:
    """The body of the playback thread: one :meth:`tick` per turn.

    While the timeline plays, each due slot of the :class:`FrameScheduler` draws
    one frame: the timeline advances by the time between this slot's deadline
    and the previous frame's (so skipped slots are skipped *time*, and the
    timeline stays locked to the wall clock), inside ``atomic()`` (the scene
    and plot updates of a frame leave as one batch). ``on_start``/``on_stop``
    run when a playback starts and stops (paused, or stopped at the end).
    ``clock`` and ``sleep`` are injectable (tests use a fake clock).
    """

    def __init__(
        self,
        timeline: Timeline,
        *,
        fps: float = 60.0,
        late_s: float = LATE_S,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], object] = time.sleep,
        atomic: Callable[[], AbstractContextManager[object]] = nullcontext,
        on_start: Callable[[], None] | None = None,
        on_stop: Callable[[], None] | None = None,
    ) -> None:
        self.timeline = timeline
        self.scheduler = FrameScheduler(fps, late_s=late_s)
        self.clock, self.sleep, self.atomic = clock, sleep, atomic
        self.on_start, self.on_stop = on_start, on_stop
        self._last_deadline = 0.0
        #: When a list, each frame appends (deadline, begin, done) clock readings and the
        #: thread's CPU seconds in the update (wall minus CPU: time the OS ran others).
        self.trace: list[tuple[float, float, float, float]] | None = None
        #: Background work in small units (``idle()`` does one; False: nothing left), run
        #: when paused, and while playing when the next deadline is ``IDLE_MIN_S`` away.
        self.idle: Callable[[], bool] | None = None

    @property
    def stats(self) -> PlaybackStats:
        """Counts over every playback so far."""
        return self.scheduler.stats

    def _idle(self) -> bool:
        return self.idle is not None and self.idle()

    def tick(self) -> None:
        """Wait for the next slot, or draw the frame of the current one."""
        tl, sched = self.timeline, self.scheduler
        if not tl.playing:
            if sched.running:
                sched.stop()
                if self.on_stop is not None:
                    self.on_stop()
            if not self._idle():
                self.sleep(sched.period)
            return
        if not sched.running:
            if self.on_start is not None:
                self.on_start()
            sched.start(self.clock())
            self._last_deadline = sched.deadline
        wait = sched.delay(self.clock())
        if wait > 0:
            if wait < IDLE_MIN_S or not self._idle():
                self.sleep(wait)
            return
        begin, cpu = self.clock(), time.thread_time()
        deadline = sched.begin(begin)
        with self.atomic():
            tl.advance(deadline - self._last_deadline)
        self._last_deadline = deadline
        done = self.clock()
        sched.end(done)
        if self.trace is not None:
            self.trace.append((deadline, begin, done, time.thread_time() - cpu))


#: While playing, the time slider follows at most this often (s); at once when paused.
SLIDER_PERIOD_S = 0.05


class TimelineGui:
    """viser controls for a :class:`Timeline`, with a :class:`PlaybackLoop` thread at ``fps``.

    ``frames`` / ``late_frames`` count the frames drawn while playing and the
    slots without an on-time frame (:class:`PlaybackStats`). With ``freeze_gc``
    the objects alive when playback starts are moved out of the garbage
    collector's generations (:func:`gc.freeze`, counted by
    :data:`twin.realtime.GC_FREEZE`) until it stops, so a full
    collection (25-40 ms over a studio's heap, measured) cannot stall a frame.
    """

    def __init__(
        self,
        server: object,
        timeline: Timeline,
        *,
        fps: float = 60.0,
        order: float | None = None,
        freeze_gc: bool = True,
    ) -> None:
        import viser

        if not isinstance(server, viser.ViserServer):
            raise TwinInputError("TimelineGui needs a viser.ViserServer")
        self.timeline = tl = timeline
        self.fps = fps
        self.freeze_gc = freeze_gc
        self._frozen = False  # holds twin.realtime.GC_FREEZE
        gui = server.gui
        self._updating = False
        self._slider_at = -math.inf
        with gui.add_folder("Timeline", order=order):
            self.slider = gui.add_slider(
                "t (s)",
                min=tl.t_start,
                max=max(tl.t_end, tl.t_start + tl.step_s),
                step=tl.step_s,
                initial_value=tl.t,
            )
            self.play = gui.add_checkbox("Play", initial_value=False)
            self.buttons = buttons = gui.add_button_group("Step", STEP_BUTTONS)
            self.speed = gui.add_dropdown("Speed", SPEEDS, initial_value="1")
            self.loop = gui.add_checkbox("Loop", initial_value=True)
            labels = self._labels()
            self.events = gui.add_dropdown("Jump to event", labels, initial_value=labels[0])

        @self.slider.on_update
        def _(_: object) -> None:
            if not self._updating:
                tl.seek(float(self.slider.value))

        @self.play.on_update
        def _(_: object) -> None:
            tl.playing = bool(self.play.value)

        @self.speed.on_update
        def _(_: object) -> None:
            tl.speed = float(self.speed.value)

        @self.loop.on_update
        def _(_: object) -> None:
            tl.loop = bool(self.loop.value)

        @buttons.on_click
        def _(event: object) -> None:
            self.press(str(buttons.value))

        @self.events.on_update
        def _(_: object) -> None:
            if self._updating:
                return
            for m, label in zip(tl.markers, self._labels(), strict=False):
                if label == self.events.value:
                    tl.seek(m.t)

        tl.on_change(self._reflect)
        self._stop = threading.Event()
        self.playback = PlaybackLoop(
            tl, fps=fps, sleep=self._stop.wait, atomic=server.atomic,
            on_start=self._started, on_stop=self._stopped,
        )  # fmt: skip
        self._thread = threading.Thread(target=self._run, name="timeline", daemon=True)
        self._thread.start()

    @property
    def frames(self) -> int:
        """Frames drawn while playing."""
        return self.playback.stats.frames

    @property
    def late_frames(self) -> int:
        """Slots without an on-time frame (late frames plus skipped slots)."""
        return self.playback.stats.missed

    def _labels(self) -> tuple[str, ...]:
        return tuple(f"{m.t:.3f} s  {m.label}" for m in self.timeline.markers) or (NO_EVENTS,)

    def press(self, button: str) -> float:
        """Act as if step button ``button`` (one of :data:`STEP_BUTTONS`) was clicked."""
        tl = self.timeline
        if button == STEP_BUTTONS[0]:
            tl.seek(tl.t_start)
        elif button == STEP_BUTTONS[1]:
            tl.step(-1)
        elif button == STEP_BUTTONS[2]:
            tl.step(1)
        elif button == STEP_BUTTONS[3]:
            tl.seek(tl.t_end)
        elif button == STEP_BUTTONS[4]:
            m = tl.prev_marker()
            tl.seek(m.t if m is not None else tl.t_start)
        elif button == STEP_BUTTONS[5]:
            m = tl.next_marker()
            if m is not None:
                tl.seek(m.t)
        return tl.t

    def refresh(self) -> None:
        """Show the timeline's (new) range, step and markers."""
        tl = self.timeline
        self._updating = True
        try:
            self.slider.min = tl.t_start
            self.slider.max = max(tl.t_end, tl.t_start + tl.step_s)
            self.slider.step = tl.step_s
            self.slider.value = tl.t  # type: ignore[misc]
            labels = self._labels()
            self.events.options = labels
            self.events.value = labels[0]  # type: ignore[misc]
            self.play.value = tl.playing  # type: ignore[misc]
        finally:
            self._updating = False

    def _reflect(self, t: float) -> None:
        now = time.monotonic()
        if self.timeline.playing and now - self._slider_at < SLIDER_PERIOD_S:
            return
        self._slider_at = now
        self._updating = True
        try:
            self.slider.value = t  # type: ignore[misc]
        finally:
            self._updating = False

    def _started(self) -> None:
        if self.freeze_gc and not self._frozen:
            GC_FREEZE.acquire()
            self._frozen = True

    def _stopped(self) -> None:
        self._thaw()
        self._slider_at = -math.inf
        self._reflect(self.timeline.t)
        if self.play.value:
            self.play.value = False  # type: ignore[misc]

    def _run(self) -> None:
        while not self._stop.is_set():
            self.playback.tick()

    def close(self) -> None:
        """Stop the playback thread (and undo its gc freeze if it was playing)."""
        self._stop.set()
        self._thread.join(timeout=1.0)
        if not self._thread.is_alive():
            self._thaw()

    def _thaw(self) -> None:
        if self._frozen:
            self._frozen = False
            GC_FREEZE.release()
