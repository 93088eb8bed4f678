"""``refbike analyze --manifest M [--json]``: weave eigenvalues and Bode points of every trial."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["register", "run"]


def register(subparsers: Any) -> None:
    """Add the ``analyze`` sub-command."""
    p = subparsers.add_parser("analyze", help="identify weave eigenvalues and Bode gains from trial recordings",
                              description="Analyse the trials of an experiment manifest (contract section 3).")
    p.add_argument("--manifest", required=True, help="experiment manifest (JSON)")
    p.add_argument("--windows", choices=("default", "auto", "manifest"), default="default",
                   help="analysis windows: the manifest's if it has them (default), automatic segmentation, "
                        "or only the manifest's")
    p.add_argument("--method", choices=("default", "thesis"), default="default",
                   help="estimators: bounded fit + sine-fit Bode with uncertainty (default) or the thesis's own")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Run the analysis and return the JSON-able result."""
    from refbike.trials.analysis import analyse_experiment
    from refbike.trials.manifest import load_experiment

    experiment = load_experiment(args.manifest)
    return analyse_experiment(experiment, windows=args.windows, method=args.method).as_dict()
