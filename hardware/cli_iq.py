"""``twin emulate iq``: IQ motor modules on pseudo-terminals, one per motor.

Prints one JSON line ``{"pty": FIRST, "ptys": {"m1": ..., "m2": ...}, ...}``
and serves until interrupted (Ctrl-C or SIGTERM; exit 0) or ``--duration``
seconds. Each motor answers as module id 0 on its own pty, like one USB
adapter per motor. Also runnable alone: ``python -m hardware.cli_iq ...``.

``--scenario serpentine``: the tendon actuator m1 is backed by the sim2d
serpentine twin (:mod:`hardware.serpentine_plant`), which follows the
commands the module receives (``ctrl_velocity`` > 0 closes the chain on the
cylinder; the torque read back is the tendon's).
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

SCENARIOS = ("pick", "dynamic", "serpentine")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``twin emulate iq``."""
    p.add_argument("--scenario", choices=SCENARIOS, default="pick", help="rig (default pick)")
    p.add_argument("--baud", type=int, default=2_000_000, help="wire rate, bit/s (default 2e6)")
    p.add_argument(
        "--torque-noise",
        type=float,
        default=0.2,
        metavar="F",
        help="torque/current error fraction, uniform ±F (default 0.2, §4.2.1)",
    )
    p.add_argument("--latency-us", type=float, default=50.0, help="module processing latency")
    p.add_argument(
        "--latency-timer-ms",
        type=float,
        default=1.0,
        help="USB adapter (FTDI) latency timer; 16 is the FTDI default, 0 = bare UART (default 1)",
    )
    p.add_argument("--jitter-us", type=float, default=0.0, help="extra uniform latency")
    p.add_argument("--corrupt-rate", type=float, default=0.0, help="P(reply byte corrupted)")
    p.add_argument("--truncate-rate", type=float, default=0.0, help="P(reply truncated)")
    p.add_argument("--drop-rate", type=float, default=0.0, help="P(request ignored)")
    p.add_argument("--link-dir", metavar="DIR", help="also make stable symlinks DIR/m1 ...")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument("--seed", type=int, default=0, help="noise and fault seed")
    p.add_argument(
        "--object",
        metavar="NAME",
        help="--scenario serpentine: round library object the twin grasps "
        "(default t62-01-coffee-package)",
    )
    p.add_argument(
        "--position",
        choices=("A", "B", "C"),
        help="--scenario serpentine: palm position of the object (Fig. 6.7; default B)",
    )


def register_emulate(sub: Any) -> None:
    """Add ``iq`` under ``twin emulate``."""
    p: argparse.ArgumentParser = sub.add_parser(
        "iq",
        help="IQ Motion Control motor modules (IQUART) on ptys",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )
    add_arguments(p)
    p.set_defaults(func=run_emulate)


@frozen_gc()  # a real-time server: no full collection over the heap (twin.realtime)
def run_emulate(args: argparse.Namespace) -> int:
    """Start the scenario's emulators, print the JSON line, serve until told to stop."""
    from hardware.iq_emulator import Faults, SensorNoise, emulate
    from hardware.iq_plant import PlantError, scenario_plants

    if args.duration is not None and not args.duration > 0:
        raise PlantError(f"--duration must be > 0 s, got {args.duration}")
    noise = SensorNoise(torque_fraction=args.torque_noise)
    faults = Faults(
        corrupt_rate=args.corrupt_rate,
        truncate_rate=args.truncate_rate,
        drop_rate=args.drop_rate,
        latency_s=args.latency_us * 1e-6,
        jitter_s=args.jitter_us * 1e-6,
    )
    twin = _serpentine_twin(args)
    plants: dict[str, Any] = (
        dict(scenario_plants(args.scenario)) if twin is None else {"m1": twin.motor_plant()}
    )
    emulators = emulate(
        plants,
        baudrate=args.baud,
        noise=noise,
        faults=faults,
        link_dir=args.link_dir,
        latency_timer_s=args.latency_timer_ms * 1e-3,
        seed=args.seed,
    )
    if twin is not None:
        plants["m1"].align(emulators["m1"].clock_origin_ns)
        twin.start()
    stop = threading.Event()

    def _on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, _on_signal)
    try:
        ptys = {name: em.pty_path for name, em in emulators.items()}
        line: dict[str, Any] = {"pty": next(iter(ptys.values())), "ptys": ptys}
        line["scenario"] = args.scenario
        if twin is not None:
            line["object"] = twin.label
        if args.link_dir:
            line["links"] = {name: em.port for name, em in emulators.items()}
        sys.stdout.write(json.dumps(line) + "\n")
        sys.stdout.flush()
        try:
            stop.wait(args.duration)
        except KeyboardInterrupt:
            pass
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        for em in emulators.values():
            em.close()
        if twin is not None:
            twin.close()
    return 0


def _serpentine_twin(args: argparse.Namespace) -> Any:
    """The sim2d serpentine twin behind m1 for ``--scenario serpentine`` (else None)."""
    from hardware.iq_plant import PlantError

    if args.scenario != "serpentine":
        given = [k for k, v in (("--object", args.object), ("--position", args.position)) if v]
        if given:
            verb = "applies" if len(given) == 1 else "apply"
            raise PlantError(f"{', '.join(given)} {verb} only to --scenario serpentine")
        return None
    from hardware.serpentine_plant import SerpentineScene, SerpentineTwin

    scene = SerpentineScene(
        object_name=args.object or SerpentineScene().object_name, position=args.position or "B"
    )
    return SerpentineTwin(scene)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m hardware.cli_iq``: the same as ``twin emulate iq``."""
    from hardware.standalone import standalone_main

    return standalone_main(
        "twin emulate iq",
        description=__doc__,
        add_arguments=add_arguments,
        run=run_emulate,
        argv=argv,
    )


if __name__ == "__main__":
    raise SystemExit(main())
