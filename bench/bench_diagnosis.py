"""Full diagnosis of the thesis recordings: wall time on 1 and 2 Dask workers, and the four error ratios.

Run: ``.venv/bin/python bench/bench_diagnosis.py [--workers 1 2] [--against OLD_CHECKOUT [--rounds R]]``.

Prints the diagnosis on each number of workers of a local Dask cluster (the cluster the
sensitivity studies use), the time ratio of the last to the first (target: 2 workers at most
0.6x the time of 1) and whether the reports agree (the four ratios to 1e-6); then the best
model's errors as a share of RefBike's nominal errors, beside the thesis's best single-effect
ratios (Table 4-1). With ``--against`` it also times this checkout's in-process diagnosis against
another checkout's (e.g. ``git worktree add /tmp/old <commit>``), alternating R rounds in fresh
processes, and prints the per-round ratios with the load average (the machine is shared).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from refbike.diagnosis.report import diagnose
from refbike.sensitivity.runner import open_client
from refbike.trials.analysis import analyse_experiment
from refbike.trials.manifest import load_experiment

MANIFEST = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "sbw-thesis-2024" / "experiment.json"
THESIS_BEST = {"weave_sil": 0.54, "weave_mm": 0.68, "bode_sil_db": 0.61, "bode_mm_db": 0.52}
KEYS = ("weave_sil", "weave_mm", "bode_sil_db", "bode_mm_db")

# one in-process diagnosis of a checkout, timed; prints {"seconds", "cpu", "ratios", "verdict", "label", "package"}
_TIMED = """
import json, sys, time
import refbike
from refbike.diagnosis.report import diagnose
from refbike.trials.analysis import analyse_experiment
from refbike.trials.manifest import load_experiment
experiment = load_experiment(sys.argv[1])
analysis = analyse_experiment(experiment)
t0, c0 = time.perf_counter(), time.process_time()
report = diagnose(experiment, analysis)
seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
nominal, best = report["fit"]["nominal"], report["fit"]["best"]
print(json.dumps({"seconds": seconds, "cpu": cpu, "verdict": report["verdict"], "label": report["ranking"][0]["label"],
                  "ratios": {k: best[k] / nominal[k] for k in nominal}, "package": refbike.__file__}))
"""


def _ratios(report: dict[str, Any]) -> dict[str, float]:
    nominal, best = report["fit"]["nominal"], report["fit"]["best"]
    return {k: best[k] / nominal[k] for k in KEYS}


def _print_report(report: dict[str, Any]) -> None:
    nominal, best = report["fit"]["nominal"], report["fit"]["best"]
    print(f"verdict {report['verdict']}, best model: {report['ranking'][0]['label']}")
    for e in report["ranking"][0]["effects"]:
        print(f"  {e['effect']}: {e['parameters']}  95 % {e['ci95']}")
    print(f"{'measure':14s} {'nominal':>8s} {'best':>8s} {'ratio':>7s} {'thesis':>7s}")
    for key in KEYS:
        ratio = best[key] / nominal[key]
        print(f"{key:14s} {nominal[key]:8.3f} {best[key]:8.3f} {ratio:7.1%} {THESIS_BEST[key]:7.0%} {'ok' if ratio <= THESIS_BEST[key] else 'NOT MET'}")
    held = report.get("held_out", {})
    if "error_held_out" in held:
        print(f"held out ({held['held_out']}): {held['error_held_out']} vs nominal {held['error_nominal']}, improves: {held['improves']}")
    each = held.get("each_speed")
    if each:
        print(f"held out ({each['held_out']}): weave error {each['weave_error_held_out']:.3f} vs nominal "
              f"{each['weave_error_nominal']:.3f} rad/s, improves: {each['improves']}")
    band = held.get("each_frequency_band")
    if band:
        print(f"held out ({band['held_out']}, {band['bands_hz']} Hz): Bode error {band['bode_error_held_out_db']:.3f} "
              f"vs nominal {band['bode_error_nominal_db']:.3f} dB, improves: {band['improves']}")


def _on_workers(workers: list[int]) -> None:
    experiment = load_experiment(MANIFEST)
    analysis = analyse_experiment(experiment)
    times, reports = {}, {}
    for n in workers:
        t0 = time.perf_counter()
        with open_client(n_workers=n) as client:
            started = time.perf_counter() - t0
            t1 = time.perf_counter()
            reports[n] = diagnose(experiment, analysis, client=client)
            times[n] = time.perf_counter() - t1
        print(f"{n} Dask worker(s): {times[n]:.1f} s (cluster start {started:.1f} s), load {os.getloadavg()[0]:.1f}", flush=True)
    first, last = workers[0], workers[-1]
    if len(workers) > 1:
        diff = max(abs(_ratios(reports[n])[k] - _ratios(reports[first])[k]) for n in workers for k in KEYS)
        same = all(reports[n]["ranking"][0]["label"] == reports[first]["ranking"][0]["label"]
                   and reports[n]["verdict"] == reports[first]["verdict"] for n in workers)
        print(f"time {last} / {first} workers: {times[last] / times[first]:.2f} (target <= 0.6); "
              f"same verdict and best model: {same}; largest ratio difference {diff:.1e} (target <= 1e-6)")
    print(f"diagnosis of {MANIFEST.parent.name}:")
    _print_report(reports[last])


def _package_root(tree: Path) -> Path:
    """The folder holding a checkout's ``refbike`` package: ``backend/`` since the backend moved
    there, the checkout itself before (e.g. c5ddc34). A wrong root would not fail: ``refbike``
    would silently come from this venv's editable install, so the run prints where it came from."""
    root = tree / "backend" if (tree / "backend" / "refbike").is_dir() else tree
    if not (root / "refbike" / "__init__.py").is_file():
        raise SystemExit(f"no refbike package in {tree} (nor in {tree / 'backend'})")
    return root


def _against(old: Path, rounds: int) -> None:
    """Alternate fresh processes of the old checkout and this one; ratio per round."""
    here = Path(__file__).resolve().parents[1]
    roots = {"old": _package_root(old), "new": _package_root(here)}
    print(f"in-process diagnosis, this checkout vs {old} ({rounds} rounds, alternating)")
    ratios: list[float] = []
    cpu_ratios: list[float] = []
    for r in range(rounds):
        out = {}
        for name in ("old", "new"):
            env = {**os.environ, "PYTHONPATH": str(roots[name])}
            load = os.getloadavg()[0]
            run = subprocess.run([sys.executable, "-c", _TIMED, str(MANIFEST)], env=env, capture_output=True, text=True, check=True)
            out[name] = json.loads(run.stdout.strip().splitlines()[-1])
            package = Path(out[name]["package"]).resolve()
            print(f"  round {r + 1} {name}: refbike imported from {package}", flush=True)
            if not package.is_relative_to(roots[name].resolve()):
                raise SystemExit(f"{name}: refbike came from {package}, not from {roots[name]}")
            print(f"  round {r + 1} {name}: {out[name]['seconds']:.1f} s, CPU {out[name]['cpu']:.1f} s "
                  f"(load {load:.1f} -> {os.getloadavg()[0]:.1f}), "
                  f"{out[name]['verdict']}, {out[name]['label']}", flush=True)
        ratios.append(out["new"]["seconds"] / out["old"]["seconds"])
        cpu_ratios.append(out["new"]["cpu"] / out["old"]["cpu"])
        diff = max(abs(out["new"]["ratios"][k] - out["old"]["ratios"][k]) for k in KEYS)
        print(f"  round {r + 1}: new / old time {ratios[-1]:.2f} (target <= 0.5), CPU {cpu_ratios[-1]:.2f}; same verdict "
              f"{out['new']['verdict'] == out['old']['verdict']}, same best model {out['new']['label'] == out['old']['label']}, "
              f"largest ratio difference {diff:.1e} (target <= 0.01)", flush=True)
    print(f"new / old time per round: {', '.join(f'{r:.2f}' for r in ratios)}; "
          f"CPU time: {', '.join(f'{r:.2f}' for r in cpu_ratios)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, nargs="*", default=[1, 2], help="Dask workers to run on (none: skip)")
    parser.add_argument("--against", type=Path, help="another checkout to time side by side (in-process)")
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    if args.against is not None:
        _against(args.against.resolve(), args.rounds)
    if args.workers:
        _on_workers(args.workers)


if __name__ == "__main__":
    main()
