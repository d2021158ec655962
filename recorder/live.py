"""Live recording: many sample streams, one writer thread, one trial file.

Each stream (an iterable pulled on its own thread, or a callback that drivers
call) feeds a bounded queue; pushing never blocks — a full queue drops the
sample and counts it. One writer thread drains the queues into the
:class:`recorder.writer.TrialWriter` (zstd chunks of 64 KiB) and flushes every
``flush_interval_s`` (0.25 s by default), so a crash loses at most the last
flush interval plus what the queues held. ``log_time`` is the host receive
time (stamped when the sample arrives), ``publish_time`` the device time mapped
onto the host clock where a sample carries one.

A stream that raises or stalls does not stop the others: the recorder writes
an event on ``/recorder/events`` (``recording → failed``, ``recording →
stalled``, ``stalled → recording`` with the gap) and a ``foxglove.Log`` line.
A write error is logged (logger ``recorder``) and counted, and recording goes
on with what can be written; ``strict=True`` (tests) makes :meth:`stop` raise.

From :meth:`LiveRecorder.start` to :meth:`LiveRecorder.stop` the heap alive
at the start is frozen out of the garbage collector (:mod:`twin.realtime`), so
a full collection over a big caller's heap cannot stamp samples late.

The producer side (per-stream state, the non-blocking push, the pulling
thread) is in :mod:`recorder.live_streams`; this module holds the recorder and
its writer thread.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from typing import IO, Any

from recorder.clock import DeviceClockFit, HostClock
from recorder.live_streams import StreamState, make_push, pull
from recorder.samples import RecorderError as RecorderError
from recorder.samples import RecordingSummary as RecordingSummary
from recorder.samples import Sample as Sample
from recorder.samples import StreamStats as StreamStats
from recorder.schemas import RECORDER_EVENTS_TOPIC, TrialFileError, encode_json
from recorder.writer import DEFAULT_CHUNK_SIZE, STATS_METADATA, TrialWriter
from twin.realtime import GC_FREEZE
from twin.trial import Event, TrialSpec

log = logging.getLogger("recorder")

DEFAULT_FLUSH_S = 0.25
DEFAULT_QUEUE = 8192
DEFAULT_STALL_S = 0.5


class LiveRecorder:
    """Records any number of sample streams into one trial file.

    >>> rec = LiveRecorder("trial.mcap", spec=spec)          # doctest: +SKIP
    >>> rec.add_stream("m1", driver.samples())               # pulled on a thread
    >>> push = rec.add_stream("camera")                      # callback style
    >>> rec.start(); ...; summary = rec.stop()
    """

    def __init__(
        self,
        out: str | os.PathLike[str] | IO[bytes],
        *,
        spec: TrialSpec,
        flush_interval_s: float = DEFAULT_FLUSH_S,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        queue_capacity: int = DEFAULT_QUEUE,
        stall_timeout_s: float = DEFAULT_STALL_S,
        strict: bool = False,
        overwrite: bool = False,
        clock: HostClock | None = None,
        data_origin: str = "live",
    ) -> None:
        if not 0 < flush_interval_s <= 0.5:
            raise TrialFileError(f"flush_interval_s must be in (0, 0.5], got {flush_interval_s}")
        if queue_capacity < 1:
            raise TrialFileError(f"queue_capacity must be >= 1, got {queue_capacity}")
        if not stall_timeout_s > 0:
            raise TrialFileError(f"stall_timeout_s must be > 0, got {stall_timeout_s}")
        self.clock = clock or HostClock()
        self.flush_interval_s = float(flush_interval_s)
        self.strict = strict
        self._queue_capacity = queue_capacity
        self._stall_s = stall_timeout_s
        self.t0_ns = self.clock.now_ns()
        self._writer = TrialWriter(
            out,
            spec=spec,
            t0_ns=self.t0_ns,
            data_origin=data_origin,
            chunk_size=chunk_size,
            overwrite=overwrite,
            recording={
                "flush_interval_s": repr(self.flush_interval_s),
                "clock_anchor_monotonic_ns": str(self.clock.mono_anchor_ns),
            },
        )
        self.path = None if self._writer.path is None else str(self._writer.path)
        self._streams: dict[str, StreamState] = {}
        self._control: deque[tuple[str, Any]] = deque()
        self._fits: dict[str, DeviceClockFit] = {}
        self._channels: dict[str, int] = {}
        self._stop_flag: list[bool] = []  # non-empty = stop (cheapest test in hot loops)
        self._writer_done = threading.Event()
        self._thread: threading.Thread | None = None
        self._failure: BaseException | None = None
        self._errors = 0
        self._broken: OSError | None = None  # the file failed: stop writing into it
        self._started_mono = 0.0
        self._stopped_mono = 0.0
        self._finished = False
        self._gc_frozen = False  # holds twin.realtime.GC_FREEZE from start() to stop()

    # -- configuration -------------------------------------------------------------------

    def add_stream(
        self,
        name: str,
        samples: Iterable[Sample] | None = None,
        *,
        device: str | None = None,
        queue_capacity: int | None = None,
        stall_timeout_s: float | None = None,
    ) -> Callable[[Sample], bool]:
        """Add a stream; returns its non-blocking ``push(sample) -> accepted``.

        With ``samples`` (an iterable, e.g. a driver generator) a thread pulls it
        after :meth:`start`; without, drivers call ``push`` from their own thread.
        ``device`` names the clock that ``device_time_ns`` refers to (default:
        the stream name).
        """
        if self._thread is not None:
            raise TrialFileError("add streams before start()")
        if not name or name in self._streams:
            raise TrialFileError(f"stream names must be unique and non-empty, got {name!r}")
        st = StreamState(
            name,
            samples,
            capacity=queue_capacity or self._queue_capacity,
            stall_ns=round((stall_timeout_s or self._stall_s) * 1e9),
            device=device or name,
        )
        self._streams[name] = st
        return make_push(st)

    # -- running -------------------------------------------------------------------------

    def start(self) -> None:
        """Start the writer thread and one thread per iterable stream."""
        if self._thread is not None:
            raise TrialFileError("recorder already started")
        GC_FREEZE.acquire()  # no full collection over the caller's heap while recording
        self._gc_frozen = True
        self._started_mono = time.monotonic()
        now = time.monotonic_ns()
        for st in self._streams.values():
            st.last_seen_mono = now
            st.state = "running"
        self._thread = threading.Thread(
            target=self._run_writer, name="recorder-writer", daemon=True
        )
        self._thread.start()
        for st in self._streams.values():
            if st.samples is not None:
                st.thread = threading.Thread(
                    target=pull,
                    args=(st, self._stop_flag, self._stream_failed),
                    name=f"recorder-{st.name}",
                    daemon=True,
                )
                st.thread.start()

    def _stream_failed(self, st: StreamState, exc: Exception) -> None:
        """A pulled stream raised (on its thread): the writer records the failure."""
        self._control.append(("failed", (st, self.clock.now_ns(), exc)))

    def log(self, text: str, *, level: str = "info") -> None:
        """A ``foxglove.Log`` line in the file (thread-safe, non-blocking)."""
        self._control.append(("log", (self.clock.now_ns(), text, level)))

    def event(self, source: str | None, event: Event) -> None:
        """A state-machine event of ``source`` (``None``: the recorder) into the file."""
        self._control.append(("event", (source, event)))

    def snapshot(self) -> dict[str, StreamStats]:
        """Live counters per stream (for a progress line)."""
        out = {}
        for name, st in self._streams.items():
            fit = self._fits.get(st.device)
            out[name] = StreamStats(
                name, st.received, st.written, st.dropped, st.errors, st.gaps, st.state,
                clock_late=0 if fit is None else fit.rejected,
                clock_restarts=0 if fit is None else fit.restarts,
            )  # fmt: skip
        return out

    @property
    def file_size_bytes(self) -> int:
        """Current size of the output file (0 for streams)."""
        try:
            return os.path.getsize(self.path) if self.path else 0
        except OSError:
            return 0

    @property
    def elapsed_s(self) -> float:
        """Seconds since :meth:`start`."""
        if not self._started_mono:
            return 0.0
        end = self._stopped_mono or time.monotonic()
        return end - self._started_mono

    def stop(self, *, timeout_s: float = 5.0) -> RecordingSummary:
        """Stop the streams, write what is queued, finish the file; return its summary.

        Stream threads blocked inside a driver are abandoned after ``timeout_s``
        (they are daemons). In strict mode a write error is raised here.
        """
        if self._thread is None:
            raise TrialFileError("recorder was not started")
        self._stop_flag.append(True)
        deadline = time.monotonic() + timeout_s
        for st in self._streams.values():
            if st.thread is not None:
                st.thread.join(max(0.0, deadline - time.monotonic()))
        self._writer_done.set()
        self._thread.join()  # the writer always ends once the queues are written
        if self._gc_frozen:
            self._gc_frozen = False
            GC_FREEZE.release()
        self._stopped_mono = self._stopped_mono or time.monotonic()
        summary = RecordingSummary(
            path=self.path,
            duration_s=self.elapsed_s,
            message_count=self._writer.message_count,
            file_size_bytes=self.file_size_bytes,
            streams=self.snapshot(),
            errors=self._errors,
            finished=self._finished,
        )
        if self.strict and self._failure is not None:
            raise RecorderError(f"recording failed: {self._failure}") from self._failure
        return summary

    def __enter__(self) -> LiveRecorder:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._thread is not None and not self._writer_done.is_set():
            self.stop()

    # -- writer thread -------------------------------------------------------------------

    def _trial_s(self, ns: int) -> float:
        return (ns - self.t0_ns) / 1e9

    def _error(self, what: str, exc: BaseException, st: StreamState | None = None) -> None:
        self._errors += 1
        if st is not None:
            st.errors += 1
        if self._failure is None:
            self._failure = exc
        if isinstance(exc, OSError) and self._broken is None:
            # the disk is full or gone: what is on disk stays recoverable (`twin recover`);
            # writing on would interleave partial records, so the rest is counted, not written
            self._broken = exc
            log.warning(
                "recorder: the output file failed (%s); samples from now on are counted as "
                "errors, not written; recover the file with `twin recover`",
                exc,
            )
        if self._errors <= 5 or self._errors % 1000 == 0:
            log.warning(
                "recorder: %s: %s: %s (error %d)", what, type(exc).__name__, exc, self._errors
            )

    def _recorder_event(
        self, t_ns: int, source: str, target: str, guard: str, **values: float
    ) -> None:
        ev = Event(t=self._trial_s(t_ns), source=source, target=target, guard=guard, values=values)
        self._writer.write(RECORDER_EVENTS_TOPIC, "twin.Event", ev.to_dict(), log_time_ns=t_ns)
        level = "info" if target == "recording" else "warning"
        self._writer.write_log(f"{guard} ({source} → {target})", log_time_ns=t_ns, level=level)

    def _handle_control(self) -> None:
        while self._control:
            kind, payload = self._control.popleft()
            if self._broken is not None:
                continue
            try:
                if kind == "failed":
                    st, t_ns, exc = payload
                    self._recorder_event(
                        t_ns,
                        "recording",
                        "failed",
                        f"stream {st.name} raised {type(exc).__name__}: {exc}",
                        samples=float(st.received),
                    )
                    log.warning(
                        "recorder: stream %s failed: %s: %s", st.name, type(exc).__name__, exc
                    )
                elif kind == "log":
                    t_ns, text, level = payload
                    self._writer.write_log(text, log_time_ns=t_ns, level=level)
                elif kind == "event":
                    source, ev = payload
                    self._writer.write_event(source, ev)
            except Exception as exc:
                self._error(f"writing a {kind} record", exc)

    def _watchdog(self) -> None:
        if self._broken is not None:
            return
        now = time.monotonic_ns()
        for st in self._streams.values():
            if st.state != "running" or st.stalled or st.queue:
                continue
            if now - st.last_seen_mono > st.stall_ns:
                st.stalled = True
                st.gaps += 1
                try:
                    self._recorder_event(
                        self.clock.from_monotonic_ns(now),
                        "recording",
                        "stalled",
                        f"stream {st.name}: no sample for {st.stall_ns / 1e9:g} s",
                        since_s=(now - st.last_seen_mono) / 1e9,
                    )
                except Exception as exc:
                    self._error("writing a stall event", exc)

    def _channel_for(self, sample: Sample) -> int:
        cid = self._channels.get(sample.topic)
        if cid is None:
            cid = self._channels[sample.topic] = self._writer.channel(sample.topic, sample.schema)
        return cid

    def _encode(self, st: StreamState, log_ns: int, sample: Sample) -> tuple[bytes, int]:
        """Slow path: (payload bytes, publish time) of a non-bytes or device-timed sample."""
        publish = log_ns
        if sample.device_time_ns is not None:
            fit = self._fits.get(st.device)
            if fit is None:
                fit = self._fits[st.device] = DeviceClockFit()
            publish = fit.update_and_map(int(sample.device_time_ns), log_ns)
            if publish < 0:  # a wild device clock must not corrupt the chunk
                publish = log_ns
        data = sample.data
        if isinstance(data, bytes | bytearray):
            return bytes(data), publish
        if isinstance(data, Mapping):
            return encode_json(data), publish
        if hasattr(data, "timestamp") and not data.HasField("timestamp"):
            data.timestamp.FromNanoseconds(publish)
        return data.SerializeToString(), publish

    def _drain(self) -> int:
        """Write everything queued; returns the number of samples taken."""
        w = self._writer
        add = w.mcap.add_message
        seq = w.seq
        channels = self._channels
        offset = self.clock.wall_anchor_ns - self.clock.mono_anchor_ns
        total = 0
        for st in self._streams.values():
            q = st.queue
            if not q:
                continue
            if self._broken is not None:  # keep the producers flowing, count the loss
                n = len(q)
                for _ in range(n):
                    q.popleft()
                st.errors += n
                self._errors += n
                total += n
                continue
            if st.stalled:
                st.stalled = False
                first = q[0][0]
                try:
                    self._recorder_event(
                        first + offset,
                        "stalled",
                        "recording",
                        f"stream {st.name}: samples again",
                        gap_s=(first - st.last_seen_mono) / 1e9,
                    )
                except Exception as exc:
                    self._error("writing a resume event", exc)
            popleft = q.popleft
            mono = 0
            taken = todo = len(q)  # what is queued now: a busy stream cannot starve others
            bad = 0
            while todo:
                try:
                    while todo:  # hot loop: keep it lean (throughput goal, benchmarks/)
                        todo -= 1
                        mono, sample = popleft()
                        topic_name, _schema, data, device_ns, rx = sample
                        if rx is not None:
                            mono = rx
                        log_ns = mono + offset
                        cid = channels.get(topic_name)
                        if cid is None:
                            cid = self._channel_for(sample)
                        if device_ns is None and type(data) is bytes:
                            publish = log_ns
                        else:
                            data, publish = self._encode(st, log_ns, sample)
                        k = seq[cid]
                        seq[cid] = k + 1
                        add(cid, log_ns, data, publish, k & 0xFFFFFFFF)
                except Exception as exc:
                    bad += 1
                    self._error(f"stream {st.name}: cannot write a sample", exc, st)
                    if self.strict:
                        break
            n = taken - todo
            st.written += n - bad
            w.message_count += n - bad
            if mono:
                st.last_seen_mono = mono
            total += n
            if self.strict and self._failure is not None:
                break
        return total

    def _run_writer(self) -> None:
        interval = self.flush_interval_s
        next_flush = time.monotonic() + interval
        next_watch = time.monotonic() + 0.05
        try:
            while True:
                done = self._writer_done.is_set()
                if self._control:
                    self._handle_control()
                n = self._drain()
                now = time.monotonic()
                if (now >= next_flush or done) and self._broken is None:
                    try:
                        self._writer.flush()
                    except Exception as exc:
                        self._error("flushing the file", exc)
                    next_flush = now + interval
                if now >= next_watch:
                    self._watchdog()
                    next_watch = now + 0.05
                if done and not any(st.queue for st in self._streams.values()):
                    break
                if self.strict and self._failure is not None:
                    break
                if n == 0:
                    time.sleep(0.002)
        finally:
            self._stopped_mono = time.monotonic()
            self._finish()

    def _finish(self) -> None:
        if self._broken is not None:
            return  # leave the file as it is: `twin recover` keeps its complete chunks
        self._handle_control()
        stats = {k: v.to_dict() for k, v in self.snapshot().items()}
        try:
            self._writer.add_metadata(
                STATS_METADATA,
                {"json": json.dumps(stats, sort_keys=True), "errors": str(self._errors)},
            )
            self._writer.close()
            self._finished = True
        except Exception as exc:
            self._error("finishing the file (run `twin recover` on it)", exc)
