"""The producer side of a live recording: per-stream state, push and pull.

:class:`StreamState` is one stream of a :class:`recorder.live.LiveRecorder`:
its bounded queue, its counters and its state. Producers touch only the queue
and ``dropped``: :func:`make_push` gives the non-blocking ``push(sample) ->
accepted`` that drivers call from their own thread, :func:`pull` is the loop
of the thread that pulls an iterable stream. The recorder's writer thread
owns the other counters.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Iterable

from recorder.samples import Sample


class StreamState:
    """Per-stream state. Producers touch only ``queue`` and ``dropped`` (cheap); the
    writer thread owns the other counters."""

    def __init__(
        self,
        name: str,
        samples: Iterable[Sample] | None,
        *,
        capacity: int,
        stall_ns: int,
        device: str,
    ) -> None:
        self.name = name
        self.samples = samples
        # items are (time.monotonic_ns() at receive, sample)
        self.queue: deque[tuple[int, Sample]] = deque()
        self.capacity = capacity
        self.stall_ns = stall_ns
        self.device = device
        self.dropped = 0
        self.written = 0
        self.errors = 0
        self.gaps = 0
        self.last_seen_mono = 0  # receive time of the newest drained sample
        self.state = "waiting"
        self.stalled = False
        self.thread: threading.Thread | None = None

    @property
    def received(self) -> int:
        return self.written + self.errors + self.dropped + len(self.queue)


def make_push(st: StreamState) -> Callable[[Sample], bool]:
    """The stream's non-blocking ``push(sample) -> accepted``: a full queue drops and counts."""
    mono = time.monotonic_ns
    q = st.queue
    append = q.append
    cap = st.capacity

    def push(sample: Sample) -> bool:
        if len(q) < cap:
            append((mono(), sample))
            return True
        st.dropped += 1
        return False

    return push


def pull(
    st: StreamState,
    stopping: list[bool],
    failed: Callable[[StreamState, Exception], None],
) -> None:
    """Thread body of an iterable stream: queue its samples until it ends or ``stopping``.

    ``stopping`` non-empty means stop; a stream that raises is marked ``failed``
    and reported through ``failed(st, exc)``.
    """
    mono = time.monotonic_ns
    q = st.queue
    append = q.append
    cap = st.capacity
    assert st.samples is not None
    try:
        for sample in st.samples:
            if len(q) < cap:
                append((mono(), sample))
            else:
                st.dropped += 1
            if stopping:
                break
    except Exception as exc:  # a failing stream must not stop the others
        st.state = "failed"
        failed(st, exc)
        return
    if st.state == "running":
        st.state = "finished"
