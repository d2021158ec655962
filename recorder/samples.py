"""Values of live recording: samples, per-stream counters, the recording summary."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple


class Sample(NamedTuple):
    """One sample from a driver, emulator or simulator.

    ``data`` is a JSON mapping (project types), a protobuf message (Foxglove
    types) or already-encoded bytes; ``device_time_ns`` the raw device clock if
    the device has one (mapped to ``publish_time``); ``receive_mono_ns`` the
    ``time.monotonic_ns()`` at which the driver read the bytes, if it stamps
    them itself (default: when the recorder took the sample).
    """

    topic: str
    schema: str
    data: Any
    device_time_ns: int | None = None
    receive_mono_ns: int | None = None


class RecorderError(RuntimeError):
    """A write error in strict mode (tests), raised by :meth:`LiveRecorder.stop`."""


@dataclass(frozen=True)
class StreamStats:
    """Counters of one stream: received, written, dropped (queue full), errors
    (could not be written), gaps (stalls), and its state; for a device with a clock,
    ``clock_late`` (samples received too late to enter its clock fit: the host was
    held up) and ``clock_restarts`` (the fit began again: late start, clock jump) of
    :class:`recorder.clock.DeviceClockFit`."""

    name: str
    received: int
    written: int
    dropped: int
    errors: int
    gaps: int
    state: str
    clock_late: int = 0
    clock_restarts: int = 0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "received": self.received,
            "written": self.written,
            "dropped": self.dropped,
            "errors": self.errors,
            "gaps": self.gaps,
            "state": self.state,
            "clock_late": self.clock_late,
            "clock_restarts": self.clock_restarts,
        }


@dataclass(frozen=True)
class RecordingSummary:
    """What a finished recording holds."""

    path: str | None
    duration_s: float
    message_count: int
    file_size_bytes: int
    streams: Mapping[str, StreamStats] = field(default_factory=dict)
    errors: int = 0
    finished: bool = True

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {
            "out": self.path,
            "duration_s": self.duration_s,
            "message_count": self.message_count,
            "file_size_bytes": self.file_size_bytes,
            "errors": self.errors,
            "finished": self.finished,
            "streams": {k: v.to_dict() for k, v in self.streams.items()},
        }
