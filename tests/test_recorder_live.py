"""Live recording: streams on threads, drops, stalls, failing streams, write errors,
device clocks."""

from __future__ import annotations

import io
import json
import logging
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from recorder import foxglove as fx
from recorder.clock import DeviceClockFit, HostClock
from recorder.live import LiveRecorder, RecorderError, Sample
from recorder.reader import TrialFile
from recorder.recover import recover
from recorder.schemas import TrialFileError, encode_json, motor_state, object_pose
from twin.trial import Event, TrialSpec

SPEC = TrialSpec(object="box", end_effector="two-finger", mu=0.5, task="pick", synthetic=True)


def _motor_samples(name: str, n: int, *, hz: float | None = None) -> Iterator[Sample]:
    t0 = time.monotonic()
    for i in range(n):
        if hz is not None:
            ahead = t0 + i / hz - time.monotonic()
            if ahead > 0:
                time.sleep(ahead)
        yield Sample(f"/measured/motors/{name}", "twin.MotorState", motor_state(name, angle_rad=i))


def _by_topic(path: Path) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {}
    with open(path, "rb") as f:
        for _s, ch, m in make_reader(f).iter_messages(log_time_order=False):
            out.setdefault(ch.topic, []).append(m)
    return out


# --------------------------------------------------------------------------- clocks


def test_host_clock_is_wall_anchored_and_monotonic() -> None:
    c = HostClock()
    a = c.now_ns()
    b = c.now_ns()
    assert b >= a
    assert abs(a - time.time_ns()) < 50_000_000
    assert c.from_monotonic_ns(c.mono_anchor_ns) == c.wall_anchor_ns


def test_device_clock_fit_recovers_offset_and_drift_over_an_hour() -> None:
    rng = np.random.default_rng(3)
    fit = DeviceClockFit()
    host0 = 1_700_000_000_000_000_000
    dev = np.sort(rng.uniform(0, 3600e9, 5000)).astype(np.int64) + 42_000_000_000
    drift = 1 + 40e-6
    true_host = host0 + ((dev - dev[0]) * drift).astype(np.int64)
    latency = rng.uniform(0, 2e6, dev.size).astype(np.int64)  # 0–2 ms transport
    for d, h in zip(dev, true_host + latency, strict=True):
        fit.update(int(d), int(h))
    assert fit.drift == pytest.approx(drift, abs=2e-8)  # 20 ppb: 70 µs per hour
    err = np.array([fit.map_ns(int(d)) for d in dev[::50]]) - true_host[::50]
    # the fitted map sits at the mean latency (1 ms) above the true time, within 0.1 ms
    assert np.all(np.abs(err - 1e6) < 1e5), (err.min(), err.max())
    with pytest.raises(ValueError, match="no samples"):
        DeviceClockFit().map_ns(0)


def test_publish_time_maps_device_time_onto_the_host_clock(tmp_path: Path) -> None:
    path = tmp_path / "clock.mcap"
    offset_ns, drift = 100_000_000_000, 1 + 200e-6

    start: list[int] = []

    def device_stream() -> Iterator[Sample]:
        m0 = time.monotonic_ns()
        start.append(m0)
        for i in range(400):
            time.sleep(0.001)
            d = offset_ns + round((time.monotonic_ns() - m0) * drift)
            yield Sample(
                "/measured/motors/m1",
                "twin.MotorState",
                motor_state("m1", angle_rad=i, device_time_s=d / 1e9),
                d,
            )

    rec = LiveRecorder(path, spec=SPEC)
    rec.add_stream("m1", device_stream())
    rec.start()
    while rec.snapshot()["m1"].state == "running":
        time.sleep(0.01)
    rec.stop()
    msgs = _by_topic(path)["/measured/motors/m1"]
    # when each sample was made, on the host clock: its device time mapped back exactly
    made = [
        rec.clock.from_monotonic_ns(start[0] + round((json.loads(m.data)["device_time_s"] * 1e9
                                                      - offset_ns) / drift))
        for m in msgs
    ]  # fmt: skip
    err = (np.array([m.publish_time for m in msgs]) - np.array(made))[20:] / 1e6
    # the 100 s device offset and the 200 ppm are gone; what is left is the mean
    # hand-off latency of the pairs in the fit (ms; a loaded host delays some by 10+ ms)
    assert np.all(np.abs(err) < 5.0), (err.min(), err.max())
    lag = np.array([m.log_time - m.publish_time for m in msgs[20:]]) / 1e6
    assert np.median(lag) < 5.0, np.median(lag)  # received soon after, as stamped
    pub = np.array([m.publish_time for m in msgs])
    assert np.all(np.diff(pub) > 0)


# --------------------------------------------------------------------------- recording


def test_streams_of_every_payload_kind_are_recorded(tmp_path: Path) -> None:
    path = tmp_path / "rec.mcap"
    rec = LiveRecorder(path, spec=SPEC, flush_interval_s=0.05)
    rec.add_stream("m1", _motor_samples("m1", 500))
    rec.add_stream(
        "raw",
        (
            Sample(
                "/measured/motors/m2",
                "twin.MotorState",
                encode_json(motor_state("m2", angle_rad=i)),
            )
            for i in range(300)
        ),
    )
    push = rec.add_stream("cam")
    rec.event("measured", Event(t=0.01, source="a", target="b", guard="g"))
    rec.start()
    for _ in range(5):
        push(
            Sample(
                "/measured/camera/image",
                "foxglove.CompressedImage",
                fx.compressed_image(b"\xff\xd8\xff\xd9", stamp_ns=0),
            )
        )
    push(
        Sample(
            "/measured/camera/image",
            "foxglove.CompressedImage",
            fx.CompressedImage(data=b"x", format="jpeg"),
        )
    )  # no timestamp: filled in
    stamped = time.monotonic_ns() - 5_000_000  # the driver read it 5 ms ago
    push(
        Sample(
            "/measured/object_pose",
            "twin.ObjectPose",
            object_pose(0.0, 0.0, 0.1),
            receive_mono_ns=stamped,
        )
    )
    rec.log("hello", level="warning")
    time.sleep(0.1)
    summary = rec.stop()
    assert summary.finished and summary.errors == 0
    assert summary.streams["m1"].written == 500 and summary.streams["raw"].written == 300
    assert summary.streams["cam"].written == 7
    topics = _by_topic(path)
    for name, n in (("/measured/motors/m1", 500), ("/measured/motors/m2", 300)):
        seqs = sorted(m.sequence for m in topics[name])
        assert seqs == list(range(n))
        lts = [m.log_time for m in sorted(topics[name], key=lambda m: m.sequence)]
        assert lts == sorted(lts)
    with TrialFile(path) as tf:
        assert tf.spec == SPEC
        assert tf.stats()["m1"]["written"] == 500
        assert tf.recording["data_origin"] == "synthetic"
        imgs = list(tf.iter_messages(topics=["/measured/camera/image"]))
        assert imgs[-1].payload.timestamp.ToNanoseconds() == imgs[-1].publish_time_ns > 0
        trajs = tf.read()
        assert trajs["measured"].events[0].guard == "g"
        assert len(trajs["measured"].valid("m2.angle")[0]) == 300
        (pose,) = tf.iter_messages(topics=["/measured/object_pose"])
        assert pose.log_time_ns == rec.clock.from_monotonic_ns(stamped)
        logs = list(tf.iter_messages(topics=["/log"]))
        assert [m.payload.message for m in logs] == ["hello"]


def test_a_full_queue_drops_and_push_never_blocks(tmp_path: Path) -> None:
    rec = LiveRecorder(tmp_path / "d.mcap", spec=SPEC)
    push = rec.add_stream("cb", queue_capacity=10)
    s = Sample("/measured/motors/m1", "twin.MotorState", motor_state("m1", angle_rad=0.0))
    accepted = [push(s) for _ in range(15)]  # before start: nothing drains the queue
    assert accepted == [True] * 10 + [False] * 5
    assert rec.snapshot()["cb"].dropped == 5 and rec.snapshot()["cb"].received == 15
    rec.start()
    summary = rec.stop()
    assert summary.streams["cb"].written == 10 and summary.streams["cb"].dropped == 5


def test_failing_and_stalling_streams_do_not_stop_the_others(tmp_path: Path) -> None:
    path = tmp_path / "gaps.mcap"

    def raiser() -> Iterator[Sample]:
        yield from _motor_samples("m2", 30, hz=500)
        raise RuntimeError("boom: device unplugged")

    def staller() -> Iterator[Sample]:
        for i in range(40):
            if i == 20:
                time.sleep(0.8)  # the driver hangs for 0.8 s
            yield Sample(
                "/measured/links",
                "twin.LinkForces",
                {"device_time_s": None, "raw": [i], "force_n": [0.1], "angle_rad": []},
            )
            time.sleep(0.002)

    rec = LiveRecorder(path, spec=SPEC, stall_timeout_s=0.3)
    rec.add_stream("steady", _motor_samples("m1", 1200, hz=1000))
    rec.add_stream("raiser", raiser())
    rec.add_stream("staller", staller())
    rec.start()
    while rec.snapshot()["steady"].state == "running":
        time.sleep(0.02)
    summary = rec.stop()
    assert summary.streams["steady"].written == 1200  # nothing of the healthy stream lost
    assert summary.streams["raiser"].state == "failed"
    assert summary.streams["raiser"].written == 30
    assert summary.streams["staller"].written == 40 and summary.streams["staller"].gaps == 1
    with TrialFile(path) as tf:
        evs = tf.recorder_events()
        logs = [m.payload.message for m in tf.iter_messages(topics=["/log"])]
    failed = [e for e in evs if e.target == "failed"]
    assert len(failed) == 1 and "stream raiser raised RuntimeError: boom" in failed[0].guard
    stalled = [e for e in evs if e.target == "stalled"]
    resumed = [e for e in evs if e.source == "stalled" and e.target == "recording"]
    assert len(stalled) == 1 and "staller" in stalled[0].guard
    assert len(resumed) == 1 and 0.6 < resumed[0].values["gap_s"] < 1.5
    assert stalled[0].t < resumed[0].t
    assert any("boom" in m for m in logs) and any("staller" in m for m in logs)


def test_a_bad_sample_is_logged_and_skipped(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = tmp_path / "bad.mcap"
    rec = LiveRecorder(path, spec=SPEC)
    push = rec.add_stream("cb")
    rec.start()
    good = Sample("/measured/motors/m1", "twin.MotorState", motor_state("m1", angle_rad=1.0))
    with caplog.at_level(logging.WARNING, logger="recorder"):
        push(good)
        push(Sample("/measured/motors/m1", "twin.MotorState", {"name": "m1", "x": object()}))
        push(Sample("/measured/x", "no.Such.Schema", {"a": 1}))
        push(good)
        summary = rec.stop()
    assert summary.streams["cb"].written == 2 and summary.streams["cb"].errors == 2
    assert summary.finished
    assert any("cannot write a sample" in r.getMessage() for r in caplog.records)
    assert len(_by_topic(path)["/measured/motors/m1"]) == 2


def test_strict_mode_raises_on_a_write_error(tmp_path: Path) -> None:
    rec = LiveRecorder(tmp_path / "strict.mcap", spec=SPEC, strict=True)
    push = rec.add_stream("cb")
    rec.start()
    push(Sample("/measured/motors/m1", "twin.MotorState", {"name": "m1", "x": object()}))
    time.sleep(0.05)
    with pytest.raises(RecorderError, match=r"recording failed: .*not JSON serializable"):
        rec.stop()


class _FailingFile(io.RawIOBase):
    """A disk that fills up after ``limit`` bytes."""

    def __init__(self, path: Path, limit: int) -> None:
        self.f = open(path, "wb")
        self.limit = limit
        self.n = 0

    def writable(self) -> bool:
        return True

    def write(self, b: Any) -> int:
        if self.n + len(b) > self.limit:
            raise OSError(28, "No space left on device")
        self.n += len(b)
        return self.f.write(b)

    def tell(self) -> int:
        return self.n

    def flush(self) -> None:
        self.f.flush()


def _record_onto(sink: _FailingFile, *, strict: bool) -> Any:
    buf = io.BufferedWriter(sink)
    rec = LiveRecorder(buf, spec=SPEC, strict=strict, flush_interval_s=0.02)
    rec.add_stream("m1", _motor_samples("m1", 3000, hz=3000))
    rec.start()
    while rec.snapshot()["m1"].state == "running":
        time.sleep(0.01)
    try:
        return rec.stop()
    finally:
        sink.limit = 1 << 40  # let the wrapper close cleanly
        buf.close()
        sink.f.close()


def test_a_full_disk_warns_keeps_what_it_can_and_recovers(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = tmp_path / "full.mcap"
    with caplog.at_level(logging.WARNING, logger="recorder"):
        summary = _record_onto(_FailingFile(path, 20_000), strict=False)  # no exception
    assert summary.errors > 0 and not summary.finished
    assert any("No space left" in r.getMessage() for r in caplog.records)
    res = recover(path, tmp_path / "full.rec.mcap")
    assert 0 < res.messages < 3000
    with TrialFile(tmp_path / "full.rec.mcap") as tf:
        _, v = tf.read()["measured"].valid("m1.angle")
        assert v.tolist() == list(range(len(v)))  # a gap-free prefix was kept
    with pytest.raises(RecorderError, match="No space left"):
        _record_onto(_FailingFile(tmp_path / "full2.mcap", 20_000), strict=True)


def test_recorder_argument_checks(tmp_path: Path) -> None:
    with pytest.raises(TrialFileError, match=r"flush_interval_s must be in \(0, 0.5\], got 1"):
        LiveRecorder(tmp_path / "a.mcap", spec=SPEC, flush_interval_s=1)
    rec = LiveRecorder(tmp_path / "b.mcap", spec=SPEC)
    rec.add_stream("x")
    with pytest.raises(TrialFileError, match="stream names must be unique"):
        rec.add_stream("x")
    with pytest.raises(TrialFileError, match="recorder was not started"):
        rec.stop()
    rec.start()
    with pytest.raises(TrialFileError, match="add streams before start"):
        rec.add_stream("y")
    summary = rec.stop()
    assert summary.finished and summary.streams["x"].written == 0
    with TrialFile(tmp_path / "b.mcap") as tf:
        assert tf.spec == SPEC and tf.message_count == 0
