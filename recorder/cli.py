"""``twin record``, ``twin recover`` and ``twin info`` (registered by ``twin/cli.py``).

Heavy imports (mcap, protobuf) happen inside each ``run`` so ``twin --help``
stays fast.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from pathlib import Path
from types import FrameType
from typing import Any

from twin.commands import CommandResult
from twin.realtime import frozen_gc


def register(sub: Any) -> None:
    """Add the ``record``, ``recover`` and ``info`` subcommands."""
    p: argparse.ArgumentParser = sub.add_parser(
        "record",
        help="record a trial into an MCAP file",
        description="Record sample streams into one trial file (MCAP, zstd chunks, flushed "
        "every --flush-interval s). Sources: --device KIND:TARGET (repeatable; iq:PORT, "
        "ir:PORT, ur:HOST, camera:SRC), a measurement; --emulate pick|dynamic|serpentine, "
        "device emulators started on pseudo-terminals (loopback for the UR-10, rendered frames "
        "for the camera) and read through the real drivers (labelled synthetic); "
        "--synthetic TASK, made-up emulated-style streams (labelled synthetic). "
        "docs/recording-devices.md, docs/trial-files.md.",
    )
    p.add_argument(
        "--device",
        action="append",
        default=[],
        metavar="KIND:TARGET",
        help="record a device: iq:PORT[,name=m1][,rate=HZ][,baud=B][,id=N], "
        "ir:PORT[,name=force_board][,baud=B], ur:HOST[,port=P][,rate=HZ], "
        "camera:INDEX|VIDEO,marker=M[,calib=FILE][,id=N][,dict=D][,offset=X:Y][,fps=F]"
        "[,images=0|1][,quality=Q] (one camera); repeat",
    )
    p.add_argument(
        "--emulate",
        choices=("pick", "dynamic", "serpentine"),
        help="start this rig's device emulators and record them through the drivers "
        "(pick: IQ m1, m2 + camera on the sim2d pick twin + the pick state machine; dynamic: "
        "UR-10 + camera on the sim2d dynamic pick; serpentine: IQ m1 + IR board)",
    )
    p.add_argument(
        "--synthetic",
        choices=("pick", "place", "dynamic", "serpentine"),
        help="record emulated-style synthetic streams for this task (never real data)",
    )
    p.add_argument(
        "--fsm",
        choices=("pick", "serpentine", "none"),
        help="state machine in the loop: pick (Fig. 4.8) on motors m1, m2; serpentine "
        "(Fig. 6.9) on the tendon motor m1 and the IR board, for a round --object (with "
        "--device; μ = --mu or the library's); none (default: pick with --emulate pick, "
        "serpentine with --emulate serpentine, none otherwise)",
    )
    p.add_argument(
        "--rate",
        type=float,
        metavar="HZ",
        help="IQ motors: sample passes per second (default: link limit; 500 emulated)",
    )
    p.add_argument(
        "--unplug",
        action="append",
        default=[],
        metavar="NAME@T[+D]",
        help="--emulate: unplug emulated device NAME T s into the recording for D s "
        "(default 0.5), e.g. m2@0.8+0.5; repeat",
    )
    p.add_argument("--task", choices=("pick", "place", "dynamic", "serpentine"),
                   help="--device: the trial's task (default: from the devices)")  # fmt: skip
    p.add_argument("--object", metavar="NAME", help="--device: the object's name in the spec")
    p.add_argument("--mu", type=float, metavar="MU", help="--device: friction μ in the spec")
    p.add_argument("--out", required=True, metavar="FILE", help="output .mcap file")
    p.add_argument(
        "--duration", type=float, metavar="S", help="stop after S seconds (default: Ctrl-C)"
    )
    p.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    p.add_argument(
        "--flush-interval",
        type=float,
        default=0.25,
        metavar="S",
        help="seconds between flushes, at most 0.5 (default 0.25)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the synthetic/emulated streams")
    p.add_argument(
        "--no-camera",
        action="store_true",
        help="--synthetic, --emulate pick|dynamic: leave out the (emulated) camera",
    )
    p.add_argument(
        "--truth",
        action="store_true",
        help="--emulate pick|dynamic: also record the emulator's plant as the simulated source "
        "(twin compare then compares with it instead of re-simulating; serpentine always does)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--json", action="store_true", help="print one JSON object at the end")
    p.set_defaults(func=run_record)

    r: argparse.ArgumentParser = sub.add_parser(
        "recover",
        help="rewrite a truncated MCAP file into a valid one",
        description="Rewrite a truncated or unfinished MCAP file (no footer, cut mid-record) "
        "into a valid indexed one, keeping every complete chunk. Exit 0: nothing lost; "
        "3: some data lost; 2: nothing could be read.",
    )
    r.add_argument("input", metavar="IN", help="the damaged file (never modified)")
    r.add_argument("output", metavar="OUT", help="the recovered file (must differ from IN)")
    r.add_argument("--force", action="store_true", help="overwrite OUT if it exists")
    r.add_argument("--json", action="store_true", help="print one JSON object")
    r.set_defaults(func=run_recover)

    i: argparse.ArgumentParser = sub.add_parser(
        "info",
        help="what an MCAP trial file holds",
        description="Profile, duration, per-topic message counts and schemas, and the trial "
        "spec of an MCAP file (trial files and foreign MCAP files alike).",
    )
    i.add_argument("file", metavar="FILE", help="an .mcap file")
    i.add_argument("--json", action="store_true", help="print one JSON object")
    i.set_defaults(func=run_info)


# --------------------------------------------------------------------------- info


def run_info(args: argparse.Namespace) -> CommandResult:
    """Run ``twin info``."""
    from recorder.info import file_info, format_info

    info = file_info(args.file)
    return CommandResult(data=info, text=format_info(info))


# --------------------------------------------------------------------------- recover


def run_recover(args: argparse.Namespace) -> int:
    """Run ``twin recover``; returns its own exit code (0 / 3, 2 on errors)."""
    from recorder.recover import recover
    from recorder.schemas import TrialFileError

    try:
        res = recover(args.input, args.output, overwrite=args.force)
    except (TrialFileError, OSError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        sys.stderr.write(f"twin recover: error: {msg}\n")
        return 2
    if args.json:
        data = {"input": args.input, "output": args.output, "exit_code": res.exit_code}
        data.update(res.to_dict())
        sys.stdout.write(json.dumps(data) + "\n")
    else:
        state = "nothing lost" if not res.lost else f"data lost: {res.reason}"
        sys.stdout.write(
            f"recovered {res.messages} messages ({res.chunks} chunks, {res.channels} channels, "
            f"{res.metadata} metadata) from {args.input} into {args.output}; {state}\n"
        )
    sys.stdout.flush()
    return res.exit_code


# --------------------------------------------------------------------------- record


def _progress(rec: Any, duration: float | None) -> str:
    """``elapsed  size  drops  per-stream messages (drops)`` on one line."""
    snap = rec.snapshot()
    parts = [
        f"{n} {s.written}" + (f" ({s.dropped} dropped)" if s.dropped else "")
        for n, s in snap.items()
    ]
    drops = sum(s.dropped for s in snap.values())
    total = f"/{duration:g}" if duration else ""
    return (
        f"{rec.elapsed_s:6.1f}{total} s  {rec.file_size_bytes / 1e6:7.2f} MB  "
        f"drops {drops}  " + "  ".join(parts)
    )


def _check_record(args: argparse.Namespace) -> str:
    """Which source (``device``, ``emulate``, ``synthetic``); refuses bad combinations."""
    from recorder.schemas import TrialFileError

    given = [k for k in ("device", "emulate", "synthetic") if getattr(args, k)]
    if not given:
        raise TrialFileError(
            "no source to record: pass --device KIND:TARGET, --emulate pick|dynamic|serpentine "
            "or --synthetic pick|place|dynamic|serpentine"
        )
    if len(given) > 1:
        raise TrialFileError(f"record one source at a time, got --{' and --'.join(given)}")
    source = given[0]
    device_only = {"fsm": args.fsm, "rate": args.rate, "task": args.task, "object": args.object}
    device_only.update({"mu": args.mu, "unplug": args.unplug})
    if source == "synthetic" and args.truth:
        raise TrialFileError("--truth applies to --emulate, not --synthetic")
    if source == "synthetic":
        extra = [f"--{k}" for k, v in device_only.items() if v not in (None, [])]
        if extra:
            verb = "applies" if len(extra) == 1 else "apply"
            raise TrialFileError(
                f"{', '.join(extra)} {verb} to --device/--emulate, not --synthetic"
            )
    if args.duration is not None and not args.duration > 0:
        raise TrialFileError(f"--duration must be > 0 seconds, got {args.duration}")
    out = Path(args.out)
    if out.exists() and not args.force:
        raise TrialFileError(f"{out} exists; refusing to overwrite it (use --force)")
    return source


def _record_loop(
    rec: Any, args: argparse.Namespace, stop: threading.Event, close: Any, what: str, details: str
) -> tuple[Any, bool]:
    """Start, say ``twin record: recording WHAT to FILE (…): DETAILS`` on stderr, record
    until --duration or Ctrl-C/SIGTERM; returns (summary, interrupted).

    ``close()`` ends the sources (after ``stop`` is set, before the file is finished).
    """

    def _term(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, _term)
    tty = sys.stderr.isatty() and not args.quiet
    interrupted = False
    summary = None
    try:
        rec.start()
        until = f"{args.duration:g} s" if args.duration else "Ctrl-C to stop"
        tail = f": {details}" if details else ""
        sys.stderr.write(f"twin record: recording {what} to {args.out} ({until}){tail}\n")
        sys.stderr.flush()
        end = None if args.duration is None else time.monotonic() + args.duration
        while end is None or time.monotonic() < end:
            time.sleep(0.25 if end is None else max(0.0, min(0.25, end - time.monotonic())))
            if tty:
                sys.stderr.write("\r" + _progress(rec, args.duration) + "\x1b[K")
                sys.stderr.flush()
    except KeyboardInterrupt:
        interrupted = True
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # let the file finish
        stop.set()
        try:
            close()
        finally:
            summary = rec.stop()
            signal.signal(signal.SIGTERM, old)
    if tty:
        sys.stderr.write("\n")
    return summary, interrupted


def _result(summary: Any, data: dict[str, Any], out: Path) -> CommandResult:
    drops = sum(s.dropped for s in summary.streams.values())
    lines = [
        f"recorded {summary.message_count} messages in {summary.duration_s:.2f} s to {out} "
        f"({summary.file_size_bytes / 1e6:.2f} MB, {drops} dropped, {summary.errors} errors)"
        + ("" if summary.finished else "; file not finished: run `twin recover`"),
    ]
    for name, s in summary.streams.items():
        late = f", {s.clock_late} late for the clock fit" if s.clock_late else ""
        lines.append(f"  {name}: {s.written} written, {s.dropped} dropped{late}, {s.state}")
    return CommandResult(data=data, text="\n".join(lines), exit_code=0 if summary.finished else 1)


@frozen_gc()  # a real-time recording: no full collection over the heap (twin.realtime)
def run_record(args: argparse.Namespace) -> CommandResult:
    """Run ``twin record``."""
    source = _check_record(args)
    if source != "synthetic":
        return _run_devices(args, source)
    from recorder.live import LiveRecorder
    from recorder.synthetic import SYNTHETIC_NOTE, synthetic_spec, synthetic_streams

    out = Path(args.out)
    spec = synthetic_spec(args.synthetic, seed=args.seed)
    rec = LiveRecorder(
        out,
        spec=spec,
        flush_interval_s=args.flush_interval,
        overwrite=args.force,
        data_origin="synthetic",
    )
    stop = threading.Event()
    for sd in synthetic_streams(
        args.synthetic,
        clock=rec.clock,
        t0_ns=rec.t0_ns,
        stop=stop,
        seed=args.seed,
        camera=not args.no_camera,
    ):
        rec.add_stream(sd.name, sd.samples, device=sd.device)
    rec.log(SYNTHETIC_NOTE, level="warning")
    what = f"SYNTHETIC {args.synthetic} trial"
    summary, interrupted = _record_loop(rec, args, stop, lambda: None, what, "")
    data = summary.to_dict()
    data["synthetic"] = True
    data["source"] = "synthetic"
    data["task"] = args.synthetic
    data["interrupted"] = interrupted
    return _result(summary, data, out)


def _run_devices(args: argparse.Namespace, source: str) -> CommandResult:
    """``--device`` / ``--emulate``: the hardware layer's session, injected by ``twin/cli.py``
    as ``args.open_devices`` (the recorder never imports the hardware layer)."""
    from recorder.live import LiveRecorder, Sample
    from recorder.schemas import TrialFileError

    opener = getattr(args, "open_devices", None)
    if opener is None:
        raise TrialFileError(
            f"--{source} needs the hardware layer, which this command was built without "
            "(run it as `twin record`)"
        )
    out = Path(args.out)
    session = opener(
        devices=args.device,
        emulate=args.emulate,
        fsm=args.fsm,
        rate_hz=args.rate,
        unplug=args.unplug,
        task=args.task,
        object_name=args.object,
        mu=args.mu,
        seed=args.seed,
        camera=False if args.no_camera else None,
        truth=True if args.truth else None,
    )
    try:
        rec = LiveRecorder(
            out,
            spec=session.spec,
            flush_interval_s=args.flush_interval,
            overwrite=args.force,
            data_origin=session.data_origin,
        )
    except BaseException:
        session.close()
        raise
    clock = rec.clock
    t0_mono = rec.t0_ns - clock.wall_anchor_ns + clock.mono_anchor_ns
    stop = threading.Event()
    try:
        for st in session.start(t0_mono_ns=t0_mono):
            rec.add_stream(
                st.name,
                (Sample(*r) for r in st.records),
                device=st.name,
                stall_timeout_s=st.stall_timeout_s,
            )
    except BaseException:
        session.close()
        rec.start()
        rec.stop()
        raise
    rec.log(
        f"twin record: {session.headline}: {session.details}",
        level="warning" if session.synthetic else "info",
    )
    summary, interrupted = _record_loop(
        rec, args, stop, session.close, session.headline, session.details
    )
    data = summary.to_dict()
    data["synthetic"] = bool(session.synthetic)
    data["source"] = source
    data["task"] = session.spec.task
    data["interrupted"] = interrupted
    data["session"] = session.info()
    return _result(summary, data, out)
