"""Recording under full garbage collections: the gc freeze (twin.realtime) on and off.

    python benchmarks/run.py realtime                     # 3 s recordings, 3 repeats
    python benchmarks/run.py realtime --heap 3000000 --duration 4 --repeats 5

A long process — a studio, a notebook, a test run — carries a big heap, and
every full collection walks all of it while no other thread runs. This runs
``twin record --emulate pick --no-camera`` in-process, side by side:

* ``small heap``: the process as it starts (the baseline);
* ``big heap, frozen``: ``--heap`` extra tracked objects (lists) alive, a full
  collection forced every ``--every`` s from a helper thread during the
  recording (what a long process's allocations trigger), and the freeze that
  ``twin record`` holds;
* ``big heap, not frozen``: the same with ``twin.realtime.GC_FREEZE`` made a
  no-op — the recorder as it was before the freeze.

For each it reads the recorded IQ replies of ``m1`` (``/measured`` source)
and prints the largest gap between replies and its 99.9th percentile, the
mean full-collection time the helper thread saw, and the ratios of the
not-frozen gaps over the frozen ones.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import io
import statistics
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from recorder.reader import TrialFile
from twin.cli import main as twin_main
from twin.realtime import GC_FREEZE


def _record(duration_s: float, every_s: float | None, out: Path) -> list[float]:
    """One recording; returns the durations of the forced full collections (s)."""
    stop = threading.Event()
    pauses: list[float] = []

    def collector() -> None:
        while not stop.wait(every_s):
            t0 = time.perf_counter()
            gc.collect()
            pauses.append(time.perf_counter() - t0)

    th = threading.Thread(target=collector, daemon=True) if every_s else None
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        if th is not None:
            th.start()
        try:
            argv = ["record", "--emulate", "pick", "--no-camera", "--out", str(out),
                    "--duration", str(duration_s), "--json"]  # fmt: skip
            code = twin_main(argv)
        finally:
            stop.set()
            if th is not None:
                th.join()
    if code != 0:
        raise SystemExit(f"twin record failed ({code}): {err.getvalue().strip()}")
    return pauses


def _gaps(path: Path) -> np.ndarray:
    with TrialFile(path) as tf:
        t, _ = tf.read()["measured"].valid("m1.angle")
    return np.diff(t)


class _NoFreeze:
    """Stand-in for GC_FREEZE's methods: the recorder as it was before the freeze."""

    def __enter__(self) -> None:
        self._saved = (GC_FREEZE.acquire, GC_FREEZE.release)
        GC_FREEZE.acquire = lambda: None  # type: ignore[method-assign]
        GC_FREEZE.release = lambda: None  # type: ignore[method-assign]

    def __exit__(self, *exc: object) -> None:
        GC_FREEZE.acquire, GC_FREEZE.release = self._saved  # type: ignore[method-assign]


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="run.py realtime", description=__doc__.split("\n")[0])
    ap.add_argument("--heap", type=int, default=2_000_000, help="extra tracked objects")
    ap.add_argument("--duration", type=float, default=3.0, help="seconds per recording")
    ap.add_argument("--every", type=float, default=0.5, help="forced full collection period, s")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    rows: dict[str, list[tuple[float, float, float]]] = {
        "small heap": [],
        "big heap, frozen": [],
        "big heap, not frozen": [],
    }
    heap: list[list[int]] = []
    with tempfile.TemporaryDirectory() as d:
        for rep in range(args.repeats):
            for name in rows:  # interleaved, so drifting load hits all three alike
                if name == "small heap":
                    heap.clear()
                    gc.collect()
                elif not heap:
                    heap.extend([i] for i in range(args.heap))
                out = Path(d) / f"{rep}-{len(name)}.mcap"
                ctx = _NoFreeze() if name.endswith("not frozen") else contextlib.nullcontext()
                with ctx:
                    pauses = _record(
                        args.duration, None if name == "small heap" else args.every, out
                    )
                g = _gaps(out)
                mean_pause = statistics.fmean(pauses) if pauses else 0.0
                rows[name].append((float(g.max()), float(np.percentile(g, 99.9)), mean_pause))
                out.unlink()
    print(f"twin record --emulate pick --no-camera, {args.duration:g} s x {args.repeats}; "
          f"big heap: {args.heap:,} lists, a full collection every {args.every:g} s")  # fmt: skip
    print(f"{'':24} {'max gap ms':>18} {'p99.9 gap ms':>18} {'full gc ms':>12}")
    for name, rs in rows.items():
        mx = "/".join(f"{r[0] * 1e3:.1f}" for r in rs)
        p = "/".join(f"{r[1] * 1e3:.1f}" for r in rs)
        gcs = "/".join(f"{r[2] * 1e3:.0f}" for r in rs)
        print(f"{name:24} {mx:>18} {p:>18} {gcs:>12}")
    fr, nf = rows["big heap, frozen"], rows["big heap, not frozen"]
    ratio_max = [b[0] / a[0] for a, b in zip(fr, nf, strict=True)]
    ratio_p = [b[1] / a[1] for a, b in zip(fr, nf, strict=True)]
    print("not frozen / frozen: max gap " + "/".join(f"{r:.1f}" for r in ratio_max)
          + ", p99.9 gap " + "/".join(f"{r:.1f}" for r in ratio_p))  # fmt: skip
    return 0
