"""``refbike eig PARAMS --speeds START:STOP:N``: tracked, labelled eigenvalues of a bicycle."""

from __future__ import annotations

import argparse
from typing import Any

from refbike.cli import _args
from refbike.dynamics.modes import MODE_NAMES, eigen_bands, eigen_sweep


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eig", help="eigenvalues over speed with weave/capsize/castor labels")
    p.add_argument("params", help="parameter set (JSON or BicycleParameters *Benchmark.txt)")
    p.add_argument("--speeds", required=True, help="START:STOP:N in m/s, e.g. 0:10:101")
    p.add_argument("--bands", action="store_true", help="add 95 %% bands from the parameter uncertainties")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    params = _args.parameter_file(args.params)
    speeds = _args.speed_range(args.speeds)
    sweep = eigen_sweep(params, speeds)
    result: dict[str, Any] = {
        "speeds": speeds.tolist(),
        "eigenvalues": [[[float(z.real), float(z.imag)] for z in row] for row in sweep.eigenvalues],
        "modes": {name: sweep.mode_pairs(name) for name in MODE_NAMES},
        "weave_speed": sweep.weave_speed,
        "capsize_speed": sweep.capsize_speed,
        "crossings": sweep.crossings,
    }
    if args.bands:
        bands = eigen_bands(params, speeds)
        result["bands"] = {
            name: {
                "real": [[float(lo), float(hi)] for lo, hi in zip(bands.lower[name].real, bands.upper[name].real)],
                "imag": [[float(lo), float(hi)] for lo, hi in zip(bands.lower[name].imag, bands.upper[name].imag)],
            }
            for name in MODE_NAMES
        }
    return result
