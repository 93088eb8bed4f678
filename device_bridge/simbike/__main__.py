"""Command line of the simulated bike: ``python -m device_bridge.simbike --listen URL | --pty``.

Prints one line ``simbike listening on <url>`` (flushed) once it accepts connections, then
serves until SIGINT or SIGTERM.

``--effects`` conceals effects of the diagnosis's effect library in the bike, e.g.
``motor_torque_gain=0.85,control_delay=0.01`` (one-parameter effects: ``NAME=VALUE``) and
``speed_sensor_calibration.slope=1.06,speed_sensor_calibration.offset=-0.12``,
``parameter_error.IBxx=2.0``, ``tire_lateral_slip.relaxation_length=0.05`` (``NAME.PARAMETER=VALUE``).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence
from typing import Any

from device_bridge.simbike.bicycle import SimulatedBicycle
from device_bridge.simbike.firmware import SimulatedFirmware
from device_bridge.simbike.server import BikeServer, FaultPlan

__all__ = ["main", "build_parser", "parse_effects"]


def parse_effects(text: str) -> list[Any]:
    """Effects from ``NAME=VALUE`` / ``NAME.PARAMETER=VALUE`` items (see the module docstring).

    Raises
    ------
    ValueError
        Naming the item at fault (unknown effect or parameter, a value out of bounds).
    """
    from refbike.diagnosis.effects import EFFECT_TYPES, make_effect

    grouped: dict[str, dict[str, float]] = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        key, sep, raw = item.partition("=")
        name, _, parameter = key.strip().partition(".")
        if not sep or name not in EFFECT_TYPES:
            raise ValueError(f"--effects: {item!r}: expected NAME=VALUE with NAME one of {', '.join(EFFECT_TYPES)}")
        try:
            value = float(raw)
        except ValueError:
            raise ValueError(f"--effects: {item!r}: {raw!r} is not a number") from None
        if not parameter:
            keys = list(getattr(EFFECT_TYPES[name], "BOUNDS", {}))
            if len(keys) != 1:
                raise ValueError(f"--effects: {item!r}: {name} has several parameters; write {name}.PARAMETER=VALUE")
            parameter = keys[0]
        grouped.setdefault(name, {})[parameter] = value
    effects = []
    for name, params in grouped.items():
        if name == "parameter_error":
            effects += [make_effect(name, {k: v}) for k, v in params.items()]
        else:
            effects.append(make_effect(name, params))
    return effects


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
    parser.add_argument("--effects", default="", help="concealed effects, e.g. motor_torque_gain=0.85,speed_sensor_calibration.slope=1.06")
    parser.add_argument("--loop-hz", type=float, default=100.0, help="wall-clock rate of the 100 Hz loop (above 100: faster than real time)")
    parser.add_argument("--schemas", default="1,2", help="table schemas the firmware runs (1: a firmware from before the compensation block)")
    parser.add_argument("--seed", type=int, default=0)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        faults = FaultPlan.parse(args.faults)
        effects = parse_effects(args.effects)
        if not 1.0 <= args.loop_hz <= 10000.0:
            raise ValueError(f"--loop-hz: must be within 1-10000, got {args.loop_hz:g}")
        try:
            schemas = tuple(int(s) for s in args.schemas.split(",") if s.strip())
        except ValueError:
            raise ValueError(f"--schemas: expected comma-separated schema ids, got {args.schemas!r}") from None
        bicycle = SimulatedBicycle(args.plant, speed=args.speed, noise_std=args.noise, seed=args.seed, effects=effects)
        firmware = SimulatedFirmware(bicycle, seed=args.seed, schemas=schemas)
    except (ValueError, OSError) as exc:
        print(f"simbike: {exc}", file=sys.stderr)
        return 2
    server = BikeServer(
        firmware,
        "pty" if args.pty else args.listen,
        baudrate=args.baud or None,
        faults=faults,
        telemetry_format="csv" if args.csv else "frames",
        loop_hz=args.loop_hz,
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
