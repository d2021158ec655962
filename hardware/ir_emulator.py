"""An IR force board on a pseudo-terminal, speaking the firmware's wire protocol.

:class:`IRBoardEmulator` behaves like the Arduino Uno running
``hardware/firmware/ir_force_board``: it resets when the host opens the port
(the pty's hang-up clears, as DTR rises on a real Uno), waits ``boot_delay_s``
(the bootloader), sends the banner, then one frame every 1/``rate_hz`` s with a
sequence number and its own ``micros()`` clock (optionally off by ``clock_ppm``
and started near the 32-bit rollover with ``clock_start_us``).

The readings come from a :class:`hardware.ir_sources.ForceSource` through the
inverse calibration (``IRCalibration.raw_from_force``), plus Gaussian noise in
counts, rounded and clipped to 10 bits. Faults (:class:`FaultConfig`): random
garbage between frames, single bit flips, truncated and dropped frames, stale
bytes on open, scheduled resets and unplugs (the pty master is closed and the
stable port link removed, as a USB device vanishes), and direct calls
:meth:`~IRBoardEmulator.reset`, :meth:`~IRBoardEmulator.unplug`,
:meth:`~IRBoardEmulator.inject`.

Every frame the board produces is kept as an :class:`EmittedFrame` (ground
truth), with its fate on the wire, so tests can check what a driver delivers.
These value types (:class:`FaultConfig`, :class:`EmittedFrame`,
:class:`EmulatorStats`, :class:`EmulatorError`) live in
:mod:`hardware.ir_emulator_types` and are importable from here.
"""

from __future__ import annotations

import contextlib
import math
import os
import queue
import select
import shutil
import tempfile
import threading
import time
import tty
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from hardware.ir_emulator_types import EmittedFrame as EmittedFrame
from hardware.ir_emulator_types import EmulatorError as EmulatorError
from hardware.ir_emulator_types import EmulatorStats as EmulatorStats
from hardware.ir_emulator_types import Fate as Fate
from hardware.ir_emulator_types import FaultConfig as FaultConfig
from hardware.ir_emulator_types import _nonneg
from hardware.ir_sources import ForceSource, RampForceSource
from hardware.irframe import FLAG_BOOT, Banner, Frame, encode_banner, encode_frame
from twin.ir_calibration import IRCalibration, default_sfh9206

FIRMWARE_VERSION = "1.0.0"
#: Stale bytes (FaultConfig.stale_bytes_on_open) arrive this long after the open.
STALE_DELAY_S = 0.01


class IRBoardEmulator:
    """A pty that streams IR-board frames from a force source (context manager).

    ``port`` is a stable symlink to the pty (``link`` or one in a private
    temporary directory): it survives unplug/replug, like
    ``/dev/serial/by-id/...``; ``slave_path`` is the current ``/dev/pts/N``.
    """

    def __init__(
        self,
        source: ForceSource | None = None,
        *,
        calibrations: Sequence[IRCalibration] | IRCalibration | None = None,
        rate_hz: int = 200,
        noise_counts: float = 0.0,
        latency_s: float = 0.0,
        jitter_s: float = 0.0,
        faults: FaultConfig | None = None,
        seed: int = 0,
        boot_delay_s: float = 0.05,
        reset_on_open: bool = True,
        clock_start_us: int = 0,
        clock_ppm: float = 0.0,
        firmware: str = FIRMWARE_VERSION,
        link: str | Path | None = None,
    ) -> None:
        self.source: ForceSource = source if source is not None else RampForceSource()
        n = int(self.source.n_links)
        if not 1 <= n <= 8:
            raise EmulatorError(f"the board has 1..8 channels, the source gives {n}")
        if calibrations is None:
            calibrations = default_sfh9206()
        cals = (
            (calibrations,) * n if isinstance(calibrations, IRCalibration) else tuple(calibrations)
        )
        if len(cals) != n:
            raise EmulatorError(f"need 1 or {n} calibrations, got {len(cals)}")
        if not 1 <= int(rate_hz) <= 1000:
            raise EmulatorError(f"rate_hz must be in 1..1000, got {rate_hz}")
        if not 0 <= int(clock_start_us) <= 0xFFFFFFFF:
            raise EmulatorError(f"clock_start_us must be a uint32, got {clock_start_us}")
        if not (math.isfinite(clock_ppm) and abs(clock_ppm) < 1e4):
            raise EmulatorError(f"clock_ppm must be within ±10000, got {clock_ppm}")
        self.calibrations = cals
        self.n_links = n
        self.rate_hz = int(rate_hz)
        self.noise_counts = _nonneg(noise_counts, "noise_counts")
        self.latency_s = _nonneg(latency_s, "latency_s")
        self.jitter_s = _nonneg(jitter_s, "jitter_s")
        self.boot_delay_s = _nonneg(boot_delay_s, "boot_delay_s")
        self.faults = faults or FaultConfig()
        self.reset_on_open = reset_on_open
        self.clock_start_us = int(clock_start_us)
        self.clock_ppm = float(clock_ppm)
        self.banner = Banner(firmware=firmware, protocol=1, channels=n, rate_hz=self.rate_hz)
        self._rng = np.random.default_rng(seed)
        self._tmpdir: str | None = None
        if link is None:
            self._tmpdir = tempfile.mkdtemp(prefix="irfb-")
            link = Path(self._tmpdir) / "ttyIRFB0"
        elif os.path.lexists(link) and not os.path.islink(link):
            raise EmulatorError(f"link {link} exists and is not a symlink: refusing to replace it")
        elif not os.path.isdir(os.path.dirname(os.path.abspath(link))):
            raise EmulatorError(f"link {link}: directory {os.path.dirname(link)!r} does not exist")
        self.port = str(link)
        self.slave_path = ""
        self._master: int | None = None
        self._cmds: queue.SimpleQueue[Callable[[], None]] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._truth: list[EmittedFrame] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._pending: deque[tuple[float, bytes, int]] = deque()
        self._recent = bytearray()  # last bytes the board sent (for stale-on-open)
        self._counts = dict.fromkeys(
            ("garbage_bursts", "banners", "boots", "unplugs", "host_opens"), 0
        )
        self._host_open = False
        self._booted = False
        self._boot_at = 0.0
        self._k = 0
        self._t0 = 0.0
        self._replug_at: float | None = None
        self._stale: tuple[float, bytes] | None = None
        self._schedule: list[tuple[float, str]] = sorted(
            [(t, "reset") for t in self.faults.reset_at_s]
            + [(t, "unplug") for t in self.faults.unplug_at_s]
        )

    # ------------------------------------------------------------ lifecycle
    def __enter__(self) -> IRBoardEmulator:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self) -> None:
        """Create the pty and the port link, power the board, start streaming."""
        if self._thread is not None:
            return
        self._t0 = time.monotonic()
        align = getattr(self.source, "align", None)
        if callable(align):  # a live source (ir_sources.ClockedForceSource) keeps our time
            align(self._t0)
        self._plug()
        self._thread = threading.Thread(target=self._run, name="ir-emulator", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop streaming, close the pty and remove the port link."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self._unplug_now()
        if self._tmpdir is not None:
            shutil.rmtree(self._tmpdir, ignore_errors=True)
            self._tmpdir = None

    @property
    def t0_monotonic(self) -> float:
        """``time.monotonic()`` at :meth:`start` (trial time zero of the source)."""
        return self._t0

    @property
    def running(self) -> bool:
        """Whether the emulator thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    # ------------------------------------------------------------ control (any thread)
    def reset(self) -> None:
        """Reset the board now (new banner, sequence and clock restart)."""
        self._cmds.put(lambda: self._reset(time.monotonic()))

    def unplug(self, duration_s: float | None = None) -> None:
        """Unplug the board now; plug it back in after ``duration_s`` (None: never)."""
        d = None if duration_s is None else _nonneg(duration_s, "duration_s")
        self._cmds.put(lambda: self._unplug_cmd(d))

    def replug(self) -> None:
        """Plug the board back in (after :meth:`unplug`)."""
        self._cmds.put(self._replug)

    def inject(self, data: bytes) -> None:
        """Write ``data`` on the wire now (e.g. garbage)."""
        payload = bytes(data)

        def send() -> None:
            self._write(payload)

        self._cmds.put(send)

    def ground_truth(self) -> tuple[EmittedFrame, ...]:
        """Every frame produced so far, in order."""
        with self._lock:
            return tuple(self._truth)

    @property
    def stats(self) -> EmulatorStats:
        """Counters so far."""
        truth = self.ground_truth()
        fates = [e.fate for e in truth]
        return EmulatorStats(
            frames=len(truth),
            sent=fates.count("sent"),
            corrupted=fates.count("corrupted"),
            dropped=fates.count("dropped"),
            unsent=fates.count("unsent"),
            **self._counts,
        )

    # ------------------------------------------------------------ internals
    def _plug(self) -> None:
        master, slave = os.openpty()
        tty.setraw(master)
        tty.setraw(slave)
        self.slave_path = os.ttyname(slave)
        os.close(slave)  # the host's open is seen as the hang-up clearing
        os.set_blocking(master, False)
        self._master = master
        self._host_open = False
        tmp = f"{self.port}.{os.getpid()}.tmp"
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        os.symlink(self.slave_path, tmp)
        os.replace(tmp, self.port)
        self._reset(time.monotonic())  # power-on reset

    def _unplug_now(self) -> None:
        if self._master is not None:
            with contextlib.suppress(OSError):
                os.close(self._master)
            self._master = None
            self._host_open = False
            self._drop_pending()
            with contextlib.suppress(OSError):
                if os.path.islink(self.port):
                    os.unlink(self.port)

    def _unplug_cmd(self, duration_s: float | None) -> None:
        if self._master is None:
            return
        self._counts["unplugs"] += 1
        self._unplug_now()
        self._replug_at = None if duration_s is None else time.monotonic() + duration_s

    def _replug(self) -> None:
        self._replug_at = None
        if self._master is None and not self._stop.is_set():
            self._plug()

    def _reset(self, now: float) -> None:
        self._counts["boots"] += 1
        self._booted = False
        self._boot_at = now
        self._k = 0
        self._drop_pending()

    def _drop_pending(self) -> None:
        """Frames still in the (emulated) transmit path are lost."""
        with self._lock:
            for _, wire, index in self._pending:
                if wire:
                    self._truth[index] = replace(self._truth[index], fate="unsent")
        self._pending.clear()

    def _board_us(self, k: int) -> int:
        """Board micros (unwrapped) of sample k of this boot, a multiple of 4 µs."""
        # micros() restarts at 0 when the sketch starts, after the bootloader;
        # setup() takes ~272 µs before the first sample (measured in simavr).
        return self.clock_start_us + 272 + 4 * round(k * 1e6 / self.rate_hz / 4)

    def _host_time(self, board_us: int) -> float:
        board_s = (board_us - self.clock_start_us) / 1e6 / (1 + self.clock_ppm * 1e-6)
        return self._boot_at + self.boot_delay_s + board_s

    def _write(self, data: bytes) -> bool:
        """Send ``data`` if a host has the port open; False if it went nowhere."""
        self._recent += data
        del self._recent[: max(0, len(self._recent) - 4096)]
        if self._master is None or not self._host_open:
            return False
        try:
            os.write(self._master, data)
        except (BlockingIOError, OSError):
            return False
        return True

    def _poll_host(self) -> None:
        if self._master is None:
            return
        p = select.poll()
        p.register(self._master, select.POLLIN | select.POLLHUP)
        events = dict(p.poll(0)).get(self._master, 0)
        if events & select.POLLIN:
            with contextlib.suppress(OSError):
                os.read(self._master, 4096)  # the board ignores what the host sends
        is_open = not events & select.POLLHUP
        if is_open and not self._host_open:
            self._host_open = True
            self._counts["host_opens"] += 1
            stale = self.faults.stale_bytes_on_open
            if stale and self._recent:
                # what a USB-serial bridge still held: delivered just after the open
                self._stale = (time.monotonic() + STALE_DELAY_S, bytes(self._recent[-stale:]))
            if self.reset_on_open:
                self._reset(time.monotonic())
        elif not is_open:
            self._host_open = False

    def _counts_of(self, forces: tuple[float, ...]) -> list[float]:
        """Noise-free counts of ``forces`` (N) through the inverse calibrations.

        One vectorised call when every link has the same calibration (the
        inverse costs ~0.14 ms a call, and the board asks 200 times a second).
        """
        cals = self.calibrations
        if all(c is cals[0] for c in cals):
            return [float(v) for v in np.atleast_1d(cals[0].raw_from_force(np.asarray(forces)))]
        return [float(c.raw_from_force(f)) for c, f in zip(cals, forces, strict=True)]

    def _make_frame(self) -> tuple[float, bytes, int]:
        k = self._k
        self._k += 1
        board_us = self._board_us(k)
        due = self._host_time(board_us)
        t_s = due - self._t0
        forces = tuple(float(f) for f in self.source.forces_at(t_s))
        raw = []
        for r0 in self._counts_of(forces):
            r = float(r0)
            if self.noise_counts:
                r += float(self._rng.normal(0.0, self.noise_counts))
            raw.append(min(1023, max(0, round(r))))
        frame = Frame(
            seq=k & 0xFFFF,
            micros=board_us & 0xFFFFFFFF,
            raw=tuple(raw),
            flags=FLAG_BOOT if k == 0 else 0,
        )
        wire = encode_frame(frame)
        fate: Fate = "sent"
        fc = self.faults
        u = float(self._rng.random())
        if u < fc.drop:
            fate, wire = "dropped", b""
        elif u < fc.drop + fc.bitflip:
            bit = int(self._rng.integers(0, 8 * len(wire)))
            flipped = bytearray(wire)
            flipped[bit // 8] ^= 1 << (bit % 8)
            fate, wire = "corrupted", bytes(flipped)
        elif u < fc.drop + fc.bitflip + fc.truncate:
            fate, wire = "corrupted", wire[: int(self._rng.integers(0, len(wire) - 1))]
        elif u < fc.drop + fc.bitflip + fc.truncate + fc.garbage:
            n = int(self._rng.integers(1, fc.garbage_max_bytes + 1))
            wire = self._rng.integers(0, 256, n, dtype=np.uint8).tobytes() + wire
            self._counts["garbage_bursts"] += 1
        if not self._host_open:
            fate = "unsent"
        with self._lock:
            index = len(self._truth)
            self._truth.append(
                EmittedFrame(
                    boot=self._counts["boots"], t_s=t_s, frame=frame, forces_n=forces, fate=fate
                )
            )
        jitter = float(self._rng.uniform(0, self.jitter_s)) if self.jitter_s else 0.0
        return due + self.latency_s + jitter, wire, index

    def _send_pending(self, now: float) -> None:
        while self._pending and self._pending[0][0] <= now:
            _, wire, index = self._pending.popleft()
            if wire and not self._write(wire):
                with self._lock:
                    self._truth[index] = replace(self._truth[index], fate="unsent")

    def _run(self) -> None:
        while not self._stop.is_set():
            now = time.monotonic()
            while True:
                try:
                    self._cmds.get_nowait()()
                except queue.Empty:
                    break
            while self._schedule and now - self._t0 >= self._schedule[0][0]:
                _, what = self._schedule.pop(0)
                if what == "reset":
                    self._reset(now)
                else:
                    self._unplug_cmd(self.faults.unplug_for_s)
            if self._master is None:
                if self._replug_at is not None and now >= self._replug_at:
                    self._replug()
                time.sleep(0.002)
                continue
            self._poll_host()
            if self._stale is not None and now >= self._stale[0]:
                stale, self._stale = self._stale[1], None
                with contextlib.suppress(OSError):
                    os.write(self._master, stale)
            if not self._booted and now >= self._boot_at + self.boot_delay_s:
                self._booted = True
                if self._write(encode_banner(self.banner)):
                    self._counts["banners"] += 1
            if self._booted:
                while self._host_time(self._board_us(self._k)) <= now:
                    self._pending.append(self._make_frame())
            self._send_pending(now)
            nxt = now + 0.002
            if self._booted:
                nxt = min(nxt, self._host_time(self._board_us(self._k)))
            if self._pending:
                nxt = min(nxt, self._pending[0][0])
            time.sleep(max(0.0, nxt - time.monotonic()))
