"""Held-out validation on the thesis recordings: each half of the experiment predicts the other.

Run: ``.venv/bin/python bench/bench_validate.py [MANIFEST]`` (default: the thesis experiment beside the
checkout). It writes two sub-manifests to a temporary folder (the impulse trials only, the sine trials
only), diagnoses each with ``refbike diagnose --json`` and predicts the other half with
``refbike validate --json``, then prints the fit block (nominal against the diagnosed model) of both.
Issue 17 asks that each half's model predicts the other half better than the nominal model does.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

DEFAULT = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "sbw-thesis-2024" / "experiment.json"
REFBIKE = Path(sys.executable).parent / "refbike"


def _sub_manifest(manifest: dict[str, Any], folder: Path, kind: str, out: Path) -> Path:
    """The manifest with only the trials of ``kind``, every path made absolute."""
    doc = {**manifest, "trials": [{**t, "file": str(folder / t["file"])} for t in manifest["trials"] if t["kind"] == kind]}
    if isinstance(doc.get("plant"), str):
        doc["plant"] = str(folder / doc["plant"])
    if isinstance(doc.get("windows"), str):
        doc["windows"] = str(folder / doc["windows"])
    path = out / f"{kind}.json"
    path.write_text(json.dumps(doc))
    return path


def _refbike(*args: str) -> dict[str, Any]:
    done = subprocess.run([str(REFBIKE), *args, "--json"], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"refbike {' '.join(args)} failed:\n{done.stderr}")
    return json.loads(done.stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("manifest", type=Path, nargs="?", default=DEFAULT)
    args = parser.parse_args()
    folder = args.manifest.resolve().parent
    manifest = json.loads(args.manifest.read_text())
    with tempfile.TemporaryDirectory(prefix="refbike-validate-") as tmp:
        out = Path(tmp)
        halves = {kind: _sub_manifest(manifest, folder, kind, out) for kind in ("impulse", "sine")}
        for fitted, predicted in (("impulse", "sine"), ("sine", "impulse")):
            report = _refbike("diagnose", "--manifest", str(halves[fitted]))
            report_path = out / f"report-{fitted}.json"
            report_path.write_text(json.dumps(report))
            fit = _refbike("validate", "--manifest", str(halves[predicted]), "--report", str(report_path))["fit"]
            print(f"fitted on the {fitted} trials, predicting the {predicted} trials:")
            for key in sorted(set(fit["nominal"]) | set(fit["best"])):
                nominal, best = fit["nominal"].get(key), fit["best"].get(key)
                if nominal is None or best is None:
                    continue
                verdict = "better" if best < nominal else "NOT better"
                print(f"  {key:14s} nominal {nominal:7.3f}  diagnosed {best:7.3f}  {verdict}")


if __name__ == "__main__":
    main()
