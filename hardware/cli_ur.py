"""``twin emulate ur``: a UR-10 RTDE server on a loopback address, playing the dynamic pick.

Prints one JSON line ``{"host": "127.0.0.1", "port": 30004, ...}`` (also the
scenario, motion, control rate, path duration and the path's peak joint speed
as a fraction of each joint's limit) once it listens, then serves until
interrupted (Ctrl-C or SIGTERM; exit 0) or ``--duration`` seconds; SIGUSR1
drops every client connection (refusing new ones for ``--refuse-for``), like a
cable pull, to exercise reconnection. ``ur_rtde``
has no port option and always dials 30004, so that is the default; give
another 127.x address with ``--host`` to run several. Also runnable alone:
``python -m hardware.cli_ur ...``.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from collections.abc import Sequence
from types import FrameType
from typing import Any

from twin.realtime import frozen_gc

SCENARIOS = ("dynamic",)


def _pair(text: str) -> tuple[float, float]:
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return float(parts[0]), float(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected x,y in metres, got {text!r}") from None


def _triple(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        if len(parts) != 3:
            raise ValueError
        return float(parts[0]), float(parts[1]), float(parts[2])
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected x,y,z in metres, got {text!r}") from None


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``twin emulate ur``."""
    p.add_argument("--scenario", choices=SCENARIOS, default="dynamic", help="trial (dynamic)")
    p.add_argument("--host", default="127.0.0.1", help="loopback address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=30004, help="TCP port (default 30004; 0 = any)")
    p.add_argument(
        "--motion", choices=("play", "servo"), default="play",
        help="play the planned path, or follow servoJ targets in input registers (default play)",
    )  # fmt: skip
    p.add_argument("--start-delay", type=float, default=0.5, metavar="S", help="hold before play")
    p.add_argument("--loop", action="store_true", help="replay the path after --loop-hold")
    p.add_argument("--loop-hold", type=float, default=0.5, metavar="S", help="hold between loops")
    p.add_argument("--latency-ms", type=float, default=0.0, help="network latency each way")
    p.add_argument("--jitter-ms", type=float, default=0.0, help="extra uniform output latency")
    p.add_argument("--joint-noise", type=float, default=0.0, metavar="RAD", help="encoder noise σ")
    p.add_argument("--servo-register", type=int, default=24, metavar="R", help="first register")
    p.add_argument(
        "--drop-after", type=float, metavar="S",
        help="drop every client once after S s of emulator time (SIGUSR1 drops them at any time)",
    )  # fmt: skip
    p.add_argument("--refuse-for", type=float, default=0.5, metavar="S", help="after a drop")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--seed", type=int, default=0, help="noise seed")
    g = p.add_argument_group("dynamic pick (defaults: docs/dynamic.md worked example)")
    g.add_argument("--object", default="t51-03-aluminum-8020", help="library object")
    g.add_argument("--mu", type=float, default=0.4, help="friction at P1")
    g.add_argument("--p1", type=_pair, default=(-0.0127, 0.25), help="P1 x,y (object frame)")
    g.add_argument("--p2", type=_pair, default=(0.0127, 0.30), help="P2 x,y (object frame)")
    g.add_argument("--h0-scale", type=float, default=1.2, metavar="K", help="h0 = K·h0_min")
    g.add_argument("--lift-duration", type=float, metavar="S", help="wrist quintic time T")
    g.add_argument(
        "--mount", type=_triple, default=(-0.15, -0.7, 0.0), metavar="X,Y,Z",
        help="plan origin in the robot base frame, m (default -0.15,-0.7,0)",
    )  # fmt: skip


def register_emulate(sub: Any) -> None:
    """Add ``ur`` under ``twin emulate``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "ur",
        help="UR-10 controller speaking RTDE on a loopback port (dynamic pick)",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    add_arguments(p)
    p.set_defaults(func=run_emulate)


@frozen_gc()  # a real-time server: no full collection over the heap (twin.realtime)
def run_emulate(args: argparse.Namespace) -> int:
    """Plan the pick, start the server, print the JSON line, serve until told to stop."""
    from hardware.ur_emulator import UrEmulator, UrEmulatorConfig, dynamic_scenario, listen
    from hardware.ur_kinematics import PlaneMount, UrKinematics

    if args.port != 0:  # fail fast (busy, no permission) before planning
        listen(args.host, args.port).close()
    kin = UrKinematics.from_library("ur10")
    config = UrEmulatorConfig(
        host=args.host,
        port=args.port,
        motion=args.motion,
        start_delay_s=args.start_delay,
        loop=args.loop,
        loop_hold_s=args.loop_hold,
        latency_s=args.latency_ms * 1e-3,
        jitter_s=args.jitter_ms * 1e-3,
        joint_noise_rad=args.joint_noise,
        seed=args.seed,
        servo_register=args.servo_register,
        duration_s=args.duration,
    )
    path = dynamic_scenario(
        object_name=args.object,
        mu=args.mu,
        p1=args.p1,
        p2=args.p2,
        h0_scale=args.h0_scale,
        lift_duration_s=args.lift_duration,
        mount=PlaneMount(args.mount),
        rate_hz=config.control_rate_hz,
    )
    emulator = UrEmulator(config, path=path, kin=kin).start()
    stop, drop = threading.Event(), threading.Event()

    def _on_signal(signum: int, frame: FrameType | None) -> None:
        (drop if signum == signal.SIGUSR1 else stop).set()

    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGUSR1):
            previous[sig] = signal.signal(sig, _on_signal)
    try:
        host, port = emulator.address
        line = {
            "host": host,
            "port": port,
            "scenario": args.scenario,
            "motion": args.motion,
            "rate_hz": config.control_rate_hz,
            "start_delay_s": config.start_delay_s,
            "path_duration_s": round(path.duration_s, 6),
            "joint_speed_ratio": [round(float(r), 4) for r in path.speed_ratio(kin)],
        }
        sys.stdout.write(json.dumps(line) + "\n")
        sys.stdout.flush()
        dropped = args.drop_after is None
        try:
            while not stop.is_set() and not emulator.stop_event.is_set():
                stop.wait(0.05)
                elapsed = emulator.arm.tick * emulator.arm.dt
                if drop.is_set() or (not dropped and elapsed >= args.drop_after):
                    emulator.drop_clients(refuse_s=args.refuse_for)
                    dropped = True
                    drop.clear()
        except KeyboardInterrupt:
            pass
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        emulator.close()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m hardware.cli_ur``: the same as ``twin emulate ur``."""
    from hardware.standalone import standalone_main

    return standalone_main(
        "twin emulate ur",
        description=__doc__,
        add_arguments=add_arguments,
        run=run_emulate,
        argv=argv,
    )


if __name__ == "__main__":
    raise SystemExit(main())
