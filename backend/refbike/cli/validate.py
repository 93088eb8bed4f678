"""``refbike validate --manifest M --report R``: a diagnosed model predicting other recordings."""

from __future__ import annotations

import argparse
from typing import Any

from refbike.cli._report import load_report
from refbike.diagnosis.validate import validate
from refbike.trials.analysis import analyse_experiment
from refbike.trials.manifest import load_experiment


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("validate", help="predict the recordings of a manifest with the model of a diagnosis report")
    p.add_argument("--manifest", required=True, help="experiment manifest (JSON) with the recordings to predict")
    p.add_argument("--report", required=True, help="diagnosis report (JSON, from refbike diagnose --json) fitted on other recordings")
    p.add_argument("--windows", choices=("default", "auto", "manifest"), default="default",
                   help="analysis windows: the manifest's where given (default), automatic, or the manifest's only")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    report = load_report(args.report)
    experiment = load_experiment(args.manifest)
    return validate(experiment, report, analyse_experiment(experiment, windows=args.windows))
