"""recorder.clock.DeviceClockFit under host stalls: late pairs stay out of the fit, a fit
built on late pairs restarts, and a device clock that jumps is followed."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from recorder import clock
from recorder.clock import DRIFT_SPAN_NS, RESTART_AFTER_NS, DeviceClockFit
from recorder.live import LiveRecorder, Sample
from recorder.schemas import motor_state
from twin.trial import TrialSpec

SPEC = TrialSpec(object="box", end_effector="fingers", mu=0.5, task="pick")
HOST0 = 1_700_000_000_000_000_000
DEV0 = 42_000_000_000


def _stream(seconds: float, hz: float, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(device ns, true host ns, received host ns) of a 100 ppm device, latency 0-2 ms."""
    rng = np.random.default_rng(seed)
    dev = DEV0 + np.arange(0, round(seconds * hz)) * round(1e9 / hz)
    true = HOST0 + ((dev - DEV0) * (1 + 100e-6)).astype(np.int64)
    return dev, true, true + rng.integers(0, 2_000_000, dev.size)


def _mapped_errors(
    fit: DeviceClockFit, dev: np.ndarray, rx: np.ndarray, true: np.ndarray
) -> np.ndarray:
    return np.array(
        [fit.update_and_map(int(d), int(h)) - int(t) for d, h, t in zip(dev, rx, true, strict=True)]
    )


def test_stalled_pairs_stay_out_of_the_fit(monkeypatch: pytest.MonkeyPatch) -> None:
    dev, true, rx = _stream(2.0, 500, seed=1)
    stalled = np.arange(50, 120, 7)  # 0.1-0.24 s: the fit is young, as after a start
    rx[stalled] += 150_000_000
    fit = DeviceClockFit()
    err = _mapped_errors(fit, dev, rx, true)
    assert fit.rejected == stalled.size and fit.restarts == 0
    # every pair, the stalled ones included, is mapped to within the latency of its true time
    assert err.min() > -1_000_000 and err.max() < 2_500_000, (err.min(), err.max())
    monkeypatch.setattr(clock, "OUTLIER_NS", 10**18)  # the plain least-squares fit
    plain = _mapped_errors(DeviceClockFit(), dev, rx, true)
    assert np.abs(plain).max() > 10_000_000  # what the rule is for


def test_a_fit_started_on_a_late_pair_restarts() -> None:
    dev, true, rx = _stream(1.0, 500, seed=2)
    rx[0] += 150_000_000  # the very first reply came after a stall
    fit = DeviceClockFit()
    err = _mapped_errors(fit, dev, rx, true)
    assert fit.restarts == 1 and fit.n == dev.size - 1
    assert np.abs(err[1:]).max() < 2_500_000, np.abs(err[1:]).max()


def test_a_device_clock_that_jumps_is_followed_after_the_restart_time() -> None:
    dev, true, rx = _stream(3.0, 500, seed=3)
    jump = 1000  # at 2 s the device restarts its clock at zero
    dev = dev.copy()
    dev[jump:] = dev[jump:] - dev[jump]
    fit = DeviceClockFit()
    err = _mapped_errors(fit, dev, rx, true)
    assert fit.restarts == 1
    k = jump + round(RESTART_AFTER_NS / 2e6) + 1  # the first pair after the outlier run
    assert np.abs(err[:jump]).max() < 2_500_000
    assert np.abs(err[k:]).max() < 2_500_000, np.abs(err[k:]).max()


def test_the_slope_is_fitted_only_over_a_long_span() -> None:
    dev, _, rx = _stream(12.0, 50, seed=4)
    fit = DeviceClockFit()
    seen = []
    for d, h in zip(dev, rx, strict=True):
        fit.update(int(d), int(h))
        seen.append((int(d) - DEV0, fit.drift))
    assert all(dr == 1.0 for span, dr in seen if span < DRIFT_SPAN_NS)
    assert abs(seen[-1][1] - (1 + 100e-6)) < 50e-6  # 100 ppm, from 12 s of 0-2 ms jitter


def test_the_recording_counts_the_samples_kept_out_of_the_clock_fit(tmp_path: Path) -> None:
    def device_stream() -> Iterator[Sample]:
        m0 = time.monotonic_ns()
        for i in range(300):
            time.sleep(0.001)
            d = time.monotonic_ns() - m0  # the device's reading, on its own clock
            if i in (150, 220):
                time.sleep(0.06)  # held up 60 ms between the reading and its arrival
            payload = motor_state("m1", angle_rad=float(i), device_time_s=d / 1e9)
            yield Sample("/measured/motors/m1", "twin.MotorState", payload, d)

    rec = LiveRecorder(tmp_path / "late.mcap", spec=SPEC)
    rec.add_stream("m1", device_stream(), device="m1")
    rec.start()
    while rec.snapshot()["m1"].state == "running":
        time.sleep(0.01)
    summary = rec.stop()
    stats = summary.streams["m1"]
    assert stats.written == 300 and stats.clock_late >= 2 and stats.clock_restarts == 0
    assert summary.to_dict()["streams"]["m1"]["clock_late"] == stats.clock_late
