"""``refbike compensate --manifest M [--report R]``: the gain table that compensates a diagnosis."""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from refbike.cli import CliError, _args
from refbike.cli._report import load_report
from refbike.diagnosis.compensate import DESIGN_AMPLITUDE, design_compensation, diagnosed_model, predicted_weaves
from refbike.diagnosis.report import diagnose
from refbike.diagnosis.safety_models import check_compensated
from refbike.dynamics.controllers import ModelMatching, SilController
from refbike.dynamics.matching import solve_reference
from refbike.trials.analysis import analyse_experiment
from refbike.trials.manifest import load_experiment


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("compensate", help="a compensated gain table from a diagnosis (contract section 5)")
    p.add_argument("--manifest", required=True, help="experiment manifest (JSON): the design and its recordings")
    p.add_argument("--report", help="diagnosis report (JSON from refbike diagnose --json); default: diagnose now")
    p.add_argument("--speeds", help="S1,S2,... m/s for the predicted weaves (default: the manifest's impulse speeds)")
    p.add_argument("--amplitude", type=float, default=DESIGN_AMPLITUDE,
                   help=f"steer-rate amplitude for Coulomb friction's describing function, rad/s (default {DESIGN_AMPLITUDE:g})")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    if not (np.isfinite(args.amplitude) and 0.01 <= args.amplitude <= 20.0):
        raise CliError(f"--amplitude: must be within 0.01-20 rad/s, got {args.amplitude!r}")
    experiment = load_experiment(args.manifest)
    spec = experiment.matching
    if spec is None:
        raise CliError(f"{args.manifest}: controller.matching is missing, so there is no design to compensate")
    if args.report:
        report = load_report(args.report)
        source = {"design": str(args.manifest), "diagnosis": str(args.report)}
    else:
        def progress(fraction: float, message: str) -> None:
            if not args.quiet:
                print(f"[{fraction:4.0%}] {message}", file=sys.stderr, flush=True)
        report = diagnose(experiment, analyse_experiment(experiment), progress=progress)
        source = {"design": str(args.manifest), "diagnosis": "diagnosed now"}
    dm = diagnosed_model(report)
    sil = SilController(experiment.sil.v_avg, experiment.sil.k_low, experiment.sil.k_high)
    reference = solve_reference(experiment.plant, dict(spec.changed), list(spec.dependent), spec.solve_at)
    design = ModelMatching(experiment.plant, reference, sil)
    rate = float(experiment.sample_rate_hz)
    result = design_compensation(design, dm, rate_hz=rate, amplitude=args.amplitude)
    if args.speeds:
        speeds = _args.speed_list(args.speeds)
    else:
        speeds = np.array(sorted({t.speed_mps for t in experiment.trials if t.kind == "impulse"}) or [2.0, 3.0, 4.0, 5.0])
    out = result.to_dict({**source, "model": dm.source or "nominal"})
    out["predicted"] = predicted_weaves(design, dm, result, speeds, rate_hz=rate, amplitude=args.amplitude)
    out["safety"] = check_compensated(design, dm, result, rate_hz=rate).to_dict()
    return out
