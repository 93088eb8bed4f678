"""``refbike diagnose --manifest M``: where recordings and model disagree, and why."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from refbike.diagnosis.report import diagnose
from refbike.trials.analysis import analyse_experiment
from refbike.trials.manifest import load_experiment


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("diagnose", help="locate the mismatch between recordings and model and explain it",
                       description="Verdicts: explained, ambiguous, no_significant_mismatch, within_parameter_uncertainty "
                                   "(the mismatch is no larger than the plant's stated parameter uncertainty allows).")
    p.add_argument("--manifest", required=True, help="experiment manifest (JSON)")
    p.add_argument("--windows", choices=("default", "auto", "manifest"), default="default",
                   help="analysis windows: the manifest's where given (default), automatic, or the manifest's only")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    experiment = load_experiment(args.manifest)
    analysis = analyse_experiment(experiment, windows=args.windows)

    def progress(fraction: float, message: str) -> None:
        if not args.quiet:
            print(f"[{fraction:4.0%}] {message}", file=sys.stderr, flush=True)

    return diagnose(experiment, analysis, progress=progress)
