"""Recordings through host stalls: torn samples and the clock fit, now and as before.

    python benchmarks/run.py stalls                  # 3 repeats, 4 stalls of 150 ms
    python benchmarks/run.py stalls --stall-ms 100 --repeats 5

Each run records ``twin record --emulate pick --truth`` for 4 s in-process while
another thread holds the interpreter (a busy loop, as a full collection or a
preempted core does) for ``--stall-ms`` four times, then compares:

* ``angle err``: the largest |recorded m1/m2 angle − the twin's truth at the
  sample's ``publish_time``| (rad; the encoder's step is 0.0015);
* ``re-run RMS``: ``twin compare --resimulate``'s pose RMS (mm), the pick re-run
  from the recorded angles against the twin's truth.

Side by side, interleaved: ``now``, and ``before`` — ``PickTwin.state`` answering
with the twin's newest state and the device-clock fit taking every pair in (two
of the fixes in docs/recording-devices.md, "Torn samples", undone; the IQ
driver's one-write passes stay in both).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

import recorder.clock
from hardware.iq_plant import MotorState
from hardware.sim_plants import KT_NM_PER_A, PickTwin
from recorder.reader import TrialFile
from twin.cli import main as twin_main

STALLS_S = (1.0, 1.7, 2.4, 3.1)


def _newest_state(self: PickTwin, k: int, t_s: float) -> MotorState:
    with self._lock:
        self._advance(t_s)
        m = self._motors()  # the newest state, whatever time was asked for
    return MotorState(m[k], m[2 + k], m[4 + k], m[4 + k] / KT_NM_PER_A)


@contextlib.contextmanager
def _before() -> Iterator[None]:
    saved = PickTwin.state, recorder.clock.OUTLIER_NS
    PickTwin.state = _newest_state  # type: ignore[method-assign]
    recorder.clock.OUTLIER_NS = 10**18
    try:
        yield
    finally:
        PickTwin.state, recorder.clock.OUTLIER_NS = saved  # type: ignore[method-assign]


def _staller(stall_s: float, stop: threading.Event) -> None:
    t0 = time.perf_counter()
    for at in STALLS_S:
        while time.perf_counter() - t0 < at:
            if stop.wait(0.003):
                return
        end = time.perf_counter() + stall_s
        while time.perf_counter() < end:  # holds the interpreter
            pass


def _cli(argv: list[str]) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = twin_main(argv)
    if code != 0:
        raise SystemExit(f"twin {' '.join(argv[:2])} failed ({code})")
    return out.getvalue()


def _run(path: Path, stall_s: float) -> tuple[float, float]:
    stop = threading.Event()
    th = threading.Thread(target=_staller, args=(stall_s, stop), daemon=True)
    th.start()
    try:
        _cli(["record", "--emulate", "pick", "--truth", "--out", str(path),
              "--duration", "4", "--json"])  # fmt: skip
    finally:
        stop.set()
        th.join()
    with TrialFile(path) as tf:
        tr = tf.read()
    err = 0.0
    for m in ("m1", "m2"):
        tt, truth = tr["simulated"].valid(f"{m}.angle")
        tm, meas = tr["measured"].valid(f"{m}.angle")
        inside = (tm > tt[0]) & (tm < tt[-1])
        err = max(err, float(np.abs(meas[inside] - np.interp(tm[inside], tt, truth)).max()))
    rerun = json.loads(_cli(["compare", str(path), "--resimulate", "--json"]))
    return err, float(rerun["pose_rms_m"])


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="run.py stalls", description=__doc__.split("\n")[0])
    ap.add_argument("--stall-ms", type=float, default=150.0)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    rows: dict[str, list[tuple[float, float]]] = {"now": [], "before": []}
    with tempfile.TemporaryDirectory() as d:
        for rep in range(args.repeats):
            for name in rows:
                path = Path(d) / f"{name}-{rep}.mcap"
                ctx = _before() if name == "before" else contextlib.nullcontext()
                with ctx:
                    rows[name].append(_run(path, args.stall_ms / 1e3))
                path.unlink()
    print(f"twin record --emulate pick --truth, 4 s, {len(STALLS_S)} stalls of "
          f"{args.stall_ms:g} ms, {args.repeats} repeats")  # fmt: skip
    print(f"{'':8} {'angle err rad':>24} {'re-run RMS mm':>24}")
    for name, rs in rows.items():
        e = "/".join(f"{r[0]:.4f}" for r in rs)
        q = "/".join(f"{r[1] * 1e3:.2f}" for r in rs)
        print(f"{name:8} {e:>24} {q:>24}")
    ratio = [b[1] / a[1] for a, b in zip(rows["now"], rows["before"], strict=True)]
    print("re-run RMS before / now: " + "/".join(f"{r:.1f}" for r in ratio))
    return 0
