"""``refbike gains --manifest M --speeds S1,S2,...``: model-matching gains of an experiment."""

from __future__ import annotations

import argparse
from typing import Any

from refbike.cli import CliError, _args
from refbike.dynamics.controllers import ModelMatching, SilController
from refbike.dynamics.gain_table import build_gain_table
from refbike.dynamics.matching import solve_reference
from refbike.trials.manifest import load_experiment


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("gains", help="model matching gains F, G and F_total per speed")
    p.add_argument("--manifest", required=True, help="experiment manifest (JSON)")
    p.add_argument("--speeds", required=True, help="S1,S2,... in m/s")
    p.add_argument("--table", action="store_true", help="also build an interpolation table for 1-8 m/s (1 %% weave bound)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    experiment = load_experiment(args.manifest)
    speeds = _args.speed_list(args.speeds)
    spec = experiment.matching
    if spec is None:
        raise CliError(f"{args.manifest}: controller.matching is missing, so there are no matching gains")
    reference = solve_reference(experiment.plant, dict(spec.changed), list(spec.dependent), spec.solve_at)
    sil = SilController(experiment.sil.v_avg, experiment.sil.k_low, experiment.sil.k_high)
    controller = ModelMatching(experiment.plant, reference, sil)
    F, G = controller.matching(speeds)
    F_total, _ = controller.gains(speeds)
    result: dict[str, Any] = {"speeds": speeds.tolist(), "F": F.tolist(), "G": G.tolist(), "F_total": F_total.tolist()}
    if args.table:
        result["table"] = build_gain_table(experiment.plant, controller).to_dict()
    return result
