"""``twin emulate ir``: an IR force board on a pseudo-terminal.

Wire it with ``register_emulate(emulate_subparsers)``. The emulator streams the
firmware's frames (docs/hardware-ir.md) from a synthetic force source, or with
``--scenario serpentine`` from the sim2d serpentine twin
(:mod:`hardware.serpentine_plant`) grasping a cylinder under its own Fig. 6.9
machine (the board alone gets no motor commands), until ``--duration`` ends or
Ctrl-C, then prints a summary (``--json``: one object). The port line goes to
stdout in text mode and to stderr with ``--json``.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from twin.commands import CommandResult
from twin.commands._args import float_list as _floats
from twin.realtime import frozen_gc


def register_emulate(sub: Any) -> None:
    """Add ``ir`` to the ``twin emulate`` subparsers."""
    p: argparse.ArgumentParser = sub.add_parser(
        "ir",
        help="emulate the IR force board (Arduino Uno, one SFH 9206 per link) on a pty",
        description="Stream IR-board frames (COBS, CRC-16, seq, micros) on a pseudo-terminal, "
        "from synthetic link forces through the inverse calibration, with optional faults.",
    )
    p.add_argument("--link", metavar="PATH", help="symlink to create for the port (stable path)")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="run S seconds")
    p.add_argument("--rate", type=int, default=200, metavar="HZ", help="frames per second")
    p.add_argument(
        "--source",
        choices=("ramp", "constant"),
        default=None,
        help="ramp (default): links 1 and 3 touch as in Fig. 6.11; constant: --forces",
    )
    p.add_argument(
        "--scenario",
        choices=("serpentine",),
        default=None,
        help="serpentine: the link forces of the sim2d serpentine twin closing on a cylinder "
        "under its own grasp state machine (Fig. 6.9), regrasping after each grasp",
    )
    p.add_argument(
        "--object",
        metavar="NAME",
        default=None,
        help="--scenario serpentine: round library object (default t62-01-coffee-package)",
    )
    p.add_argument(
        "--position",
        choices=("A", "B", "C"),
        default=None,
        help="--scenario serpentine: palm position (Fig. 6.7; default B)",
    )
    p.add_argument(
        "--regrasp",
        type=float,
        default=None,
        metavar="S",
        help="--scenario serpentine: reopen and grasp again S s after each grasp ends (2)",
    )
    p.add_argument(
        "--forces",
        type=_floats,
        default=(0.0, 0.5, 1.0, 2.0, 3.0),
        metavar="F1,F2,...",
        help="link forces (N) for --source constant (also sets the link count)",
    )
    p.add_argument("--calibration", metavar="FILE", help="IR calibration JSON (all links)")
    p.add_argument("--noise", type=float, default=0.0, metavar="COUNTS", help="ADC noise σ")
    p.add_argument("--latency", type=float, default=0.0, metavar="S", help="transport latency")
    p.add_argument("--jitter", type=float, default=0.0, metavar="S", help="extra random latency")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--boot-delay", type=float, default=0.5, metavar="S", help="bootloader wait")
    p.add_argument(
        "--no-reset-on-open", action="store_true", help="keep streaming when the port is opened"
    )
    p.add_argument("--clock-start-us", type=int, default=0, help="micros() at sketch start")
    p.add_argument("--clock-ppm", type=float, default=0.0, help="board clock error (ppm)")
    for name, what in (
        ("garbage", "random bytes before a frame"),
        ("bitflip", "one bit flipped"),
        ("truncate", "a frame cut short"),
        ("drop", "a frame not sent"),
    ):
        p.add_argument(
            f"--{name}", type=float, default=0.0, metavar="P", help=f"P per frame: {what}"
        )
    p.add_argument("--stale-bytes", type=int, default=0, metavar="N", help="stale bytes on open")
    p.add_argument("--reset-at", type=float, action="append", default=[], metavar="S")
    p.add_argument("--unplug-at", type=float, action="append", default=[], metavar="S")
    p.add_argument("--unplug-for", type=float, default=0.5, metavar="S")
    p.add_argument("--json", action="store_true", help="print one JSON object at the end")
    p.set_defaults(func=run_emulate)


@frozen_gc()  # a real-time server: no full collection over the heap (twin.realtime)
def run_emulate(args: argparse.Namespace) -> CommandResult:
    """Run ``twin emulate ir``."""
    from hardware.ir_emulator import EmulatorError, FaultConfig, IRBoardEmulator
    from hardware.ir_sources import ConstantForceSource, ForceSource, RampForceSource
    from twin.ir_calibration import IRCalibration, default_sfh9206, load_calibration

    if args.duration is not None and not args.duration > 0:
        raise EmulatorError(f"--duration must be > 0 s, got {args.duration}")
    cal: IRCalibration = (
        load_calibration(args.calibration) if args.calibration else default_sfh9206()
    )
    twin = _serpentine_twin(args, cal)
    source: ForceSource
    if twin is not None:
        source = twin.force_source()
    elif args.source == "constant":
        source = ConstantForceSource(tuple(args.forces))
    else:
        source = RampForceSource()
    faults = FaultConfig(
        garbage=args.garbage,
        bitflip=args.bitflip,
        truncate=args.truncate,
        drop=args.drop,
        stale_bytes_on_open=args.stale_bytes,
        reset_at_s=tuple(args.reset_at),
        unplug_at_s=tuple(args.unplug_at),
        unplug_for_s=args.unplug_for,
    )
    emu = IRBoardEmulator(
        source,
        calibrations=cal,
        rate_hz=args.rate,
        noise_counts=args.noise,
        latency_s=args.latency,
        jitter_s=args.jitter,
        faults=faults,
        seed=args.seed,
        boot_delay_s=args.boot_delay,
        reset_on_open=not args.no_reset_on_open,
        clock_start_us=args.clock_start_us,
        clock_ppm=args.clock_ppm,
        link=args.link,
    )
    t0 = time.monotonic()
    if twin is not None:
        twin.start()
    try:
        with emu:
            what = f"; {twin.label}" if twin is not None else ""
            line = (
                f"IR force board emulator on {emu.port} -> {emu.slave_path} "
                f"({emu.n_links} links, {emu.rate_hz} Hz, 115200 baud{what}); Ctrl-C stops"
            )
            out = sys.stderr if args.json else sys.stdout
            out.write(line + "\n")
            out.flush()
            try:
                while args.duration is None or time.monotonic() - t0 < args.duration:
                    time.sleep(0.05)
            except KeyboardInterrupt:
                pass
            stats = emu.stats
            port = emu.port
    finally:
        if twin is not None:
            twin.close()
    elapsed = time.monotonic() - t0
    data = {
        "port": port,
        "links": emu.n_links,
        "rate_hz": emu.rate_hz,
        "firmware": emu.banner.firmware,
        "duration_s": round(elapsed, 3),
        "calibration_estimated": cal.estimated,
        "stats": stats.to_dict(),
    }
    if twin is not None:
        data["scenario"] = "serpentine"
        data["twin"] = {"object": twin.label, "grasps": twin.grasps, "time_s": twin.time_s}
    text = (
        f"{stats.frames} frames in {elapsed:.1f} s: {stats.sent} sent, {stats.corrupted} "
        f"corrupted, {stats.dropped} dropped, {stats.unsent} unsent (no host); "
        f"{stats.boots} boots, {stats.unplugs} unplugs, {stats.host_opens} host opens"
    )
    return CommandResult(data=data, text=text)


def _serpentine_twin(args: argparse.Namespace, cal: Any) -> Any:
    """The self-driven serpentine twin for ``--scenario serpentine`` (None without it)."""
    from hardware.ir_emulator import EmulatorError

    scene_opts = {"--object": args.object, "--position": args.position, "--regrasp": args.regrasp}
    if args.scenario is None:
        given = [k for k, v in scene_opts.items() if v is not None]
        if given:
            verb = "applies" if len(given) == 1 else "apply"
            raise EmulatorError(f"{', '.join(given)} {verb} only to --scenario serpentine")
        return None
    if args.source is not None:
        raise EmulatorError(
            "--scenario serpentine takes the link forces from the sim2d twin; drop --source"
        )
    from hardware.serpentine_plant import SerpentineScene, SerpentineTwin

    default = SerpentineScene()
    scene = SerpentineScene(
        object_name=args.object or default.object_name, position=args.position or "B"
    )
    regrasp = 2.0 if args.regrasp is None else args.regrasp
    return SerpentineTwin(scene, calibration=cal, autopilot=True, regrasp_s=regrasp)
