"""Full diagnosis of the thesis recordings: wall time and the four error ratios.

Run: ``.venv/bin/python bench/bench_diagnosis.py``. Prints the time of ``refbike diagnose``'s
computation on this machine (target: within 60 s on 2 cores) and the best model's errors as a
share of RefBike's nominal errors, beside the thesis's best single-effect ratios (Table 4-1).
"""

from __future__ import annotations

import time
from pathlib import Path

from refbike.diagnosis.report import diagnose
from refbike.trials.analysis import analyse_experiment
from refbike.trials.manifest import load_experiment

MANIFEST = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "sbw-thesis-2024" / "experiment.json"
THESIS_BEST = {"weave_sil": 0.54, "weave_mm": 0.68, "bode_sil_db": 0.61, "bode_mm_db": 0.52}


def main() -> None:
    t0 = time.perf_counter()
    experiment = load_experiment(MANIFEST)
    report = diagnose(experiment, analyse_experiment(experiment))
    elapsed = time.perf_counter() - t0
    nominal, best = report["fit"]["nominal"], report["fit"]["best"]
    print(f"diagnosis of {MANIFEST.parent.name}: {elapsed:.1f} s (target <= 60 s), verdict {report['verdict']}")
    print(f"best model: {report['ranking'][0]['label']}")
    for e in report["ranking"][0]["effects"]:
        print(f"  {e['effect']}: {e['parameters']}  95 % {e['ci95']}")
    print(f"{'measure':14s} {'nominal':>8s} {'best':>8s} {'ratio':>7s} {'thesis':>7s}")
    for key in ("weave_sil", "weave_mm", "bode_sil_db", "bode_mm_db"):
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


if __name__ == "__main__":
    main()
