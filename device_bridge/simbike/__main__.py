"""Command line of the simulated bike: ``python -m device_bridge.simbike --listen URL | --pty``.

Prints one line ``simbike listening on <url>`` (flushed) once it accepts connections, then
serves until SIGINT or SIGTERM.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence

from device_bridge.simbike.bicycle import SimulatedBicycle
from device_bridge.simbike.firmware import SimulatedFirmware
from device_bridge.simbike.server import BikeServer, FaultPlan

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m device_bridge.simbike", description=__doc__)
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--listen", metavar="socket://HOST:PORT", help="serve on a TCP socket (PORT 0: any free port)")
    where.add_argument("--pty", action="store_true", help="serve on a new pseudo-terminal and print its path")
    parser.add_argument("--plant", help="parameter-set JSON of the bicycle (default: the shipped thesis bicycle)")
    parser.add_argument("--speed", type=float, default=4.0, help="treadmill speed, m/s (default 4)")
    parser.add_argument("--baud", type=float, default=115200, help="pace bytes at this rate; 0: unpaced (default 115200)")
    parser.add_argument("--faults", default="", help="e.g. drop_byte=0.001,flip_byte=0.001,disconnect=0.01,reboot=0.005,slow_reply=0.02,seed=1")
    parser.add_argument("--csv", action="store_true", help="emulate the existing firmware: plain CSV stream, no replies")
    parser.add_argument("--noise", type=float, default=0.0, help="sensor noise std, rad and rad/s")
    parser.add_argument("--impulse-every", type=float, default=0.0, metavar="S", help="apply a 0.1 s lean-torque push every S seconds")
    parser.add_argument("--impulse-amplitude", type=float, default=5.0, metavar="NM", help="lean torque of those pushes, N m")
    parser.add_argument("--seed", type=int, default=0)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        faults = FaultPlan.parse(args.faults)
        bicycle = SimulatedBicycle(args.plant, speed=args.speed, noise_std=args.noise, seed=args.seed)
    except (ValueError, OSError) as exc:
        print(f"simbike: {exc}", file=sys.stderr)
        return 2
    firmware = SimulatedFirmware(bicycle, seed=args.seed)
    server = BikeServer(
        firmware,
        "pty" if args.pty else args.listen,
        baudrate=args.baud or None,
        faults=faults,
        telemetry_format="csv" if args.csv else "frames",
    )
    done = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: done.set())
    server.start()
    print(f"simbike listening on {server.url}", flush=True)
    try:
        while not done.wait(args.impulse_every or 3600.0):
            if args.impulse_every:
                bicycle.impulse(args.impulse_amplitude, 0.1)  # GIL-atomic list append
    finally:
        server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
