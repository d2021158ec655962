"""Clocks of a recording: one host clock, and a fitted map per device clock.

``log_time`` of every message is the host receive time on :class:`HostClock`:
Unix-epoch nanoseconds anchored once to ``time.time_ns()`` and then advanced by
``time.monotonic_ns()``, so it never jumps when NTP steps the wall clock.

Devices with their own clock keep its raw reading in the payload
(``device_time_s``); ``publish_time`` is that reading mapped onto the host clock
by :class:`DeviceClockFit`, an online least-squares fit (robust to stalls)
``host ≈ offset + drift · device`` per device. The fit absorbs the mean
transport latency into the offset; the raw device times in the payload allow an
offline refit.
"""

from __future__ import annotations

import time


class HostClock:
    """Monotonic-anchored host clock in Unix-epoch nanoseconds."""

    def __init__(self) -> None:
        self.wall_anchor_ns = time.time_ns()
        self.mono_anchor_ns = time.monotonic_ns()

    def now_ns(self) -> int:
        """Current host time (ns since the Unix epoch, monotonic)."""
        return self.wall_anchor_ns + (time.monotonic_ns() - self.mono_anchor_ns)

    def from_monotonic_ns(self, mono_ns: int) -> int:
        """Host time of a ``time.monotonic_ns()`` reading."""
        return self.wall_anchor_ns + (mono_ns - self.mono_anchor_ns)


#: A pair received this much later than the fit predicts is a stall (the host was held
#: up between the device's reading and its arrival), not latency: kept out of the fit.
OUTLIER_NS = 20_000_000
#: Outliers in a row over this much device time mean the clock itself moved (a device
#: reset or reconnect): the fit starts again from the newest pair.
RESTART_AFTER_NS = 500_000_000
#: The slope is fitted only once the pairs span this much device time (before, drift 1:
#: over a short span latency jitter would set it, e.g. 1 ms over 0.1 s = 1 %).
DRIFT_SPAN_NS = 10_000_000_000
#: A fitted drift is kept within 1 ± this (crystals are within ~100 ppm).
MAX_DRIFT = 1e-3


class DeviceClockFit:
    """Online least-squares map from one device's clock to the host clock.

    Welford-style running means and co-moments of (device, host), centred on the
    first pair, keep the fit exact to well below a microsecond over hours.

    Receive times are the device's reading plus a latency that is never
    negative, and a host that stalls (a full garbage collection, another process
    on the core) adds tens to hundreds of milliseconds to a few of them. So:

    * a pair more than :data:`OUTLIER_NS` later than the fit predicts is mapped
      but not added (``rejected`` counts them); one more than that *earlier*
      means the pairs so far were the late ones, and the fit restarts from it;
      outliers in a row for :data:`RESTART_AFTER_NS` of device time (the device
      clock jumped) restart it too (``restarts`` counts both);
    * the slope is 1 until the pairs span :data:`DRIFT_SPAN_NS` of device time,
      then the least-squares slope within 1 ± :data:`MAX_DRIFT`.

    Measured before the outlier rule: after a 150 ms stall early in a
    recording, publish times of the emulated IQ modules were off by up to 60 ms
    for the next ~0.2 s (docs/recording-devices.md).
    """

    def __init__(self) -> None:
        self.rejected = 0
        self.restarts = 0
        self._run_from: int | None = None  # device time of the first outlier in a row
        self._reset()

    def _reset(self) -> None:
        self.n = 0
        self._d0 = 0
        self._h0 = 0
        self._md = 0.0
        self._mh = 0.0
        self._cdd = 0.0
        self._cdh = 0.0
        self._dmax = 0.0

    def update(self, device_ns: int, host_ns: int) -> None:
        """Add one (device time, host receive time) pair, both in ns (class docstring)."""
        if self.n > 0:
            late = host_ns - self.map_ns(device_ns)
            if late < -OUTLIER_NS:
                self.restarts += 1
                self._run_from = None
                self._reset()
            elif late > OUTLIER_NS:
                if self._run_from is None:
                    self._run_from = device_ns
                if abs(device_ns - self._run_from) < RESTART_AFTER_NS:
                    self.rejected += 1
                    return
                self.restarts += 1
                self._run_from = None
                self._reset()
            else:
                self._run_from = None
        if self.n == 0:
            self._d0, self._h0 = device_ns, host_ns
        d = float(device_ns - self._d0)
        h = float(host_ns - self._h0)
        self.n += 1
        self._dmax = max(self._dmax, abs(d))
        dd = d - self._md
        self._md += dd / self.n
        self._mh += (h - self._mh) / self.n
        self._cdd += dd * (d - self._md)
        self._cdh += dd * (h - self._mh)

    @property
    def drift(self) -> float:
        """d host / d device (1 + drift rate); 1 until the pairs span DRIFT_SPAN_NS."""
        if self.n < 2 or self._cdd <= 0.0 or self._dmax < DRIFT_SPAN_NS:
            return 1.0
        return min(max(self._cdh / self._cdd, 1.0 - MAX_DRIFT), 1.0 + MAX_DRIFT)

    def map_ns(self, device_ns: int) -> int:
        """Host-clock estimate of a device time (ns)."""
        if self.n == 0:
            raise ValueError("device clock fit has no samples yet")
        d = float(device_ns - self._d0)
        return self._h0 + round(self._mh + self.drift * (d - self._md))

    def update_and_map(self, device_ns: int, host_ns: int) -> int:
        """:meth:`update` then :meth:`map_ns` of the same device time."""
        self.update(device_ns, host_ns)
        return self.map_ns(device_ns)
