"""Blind-suite rates: N seeds per concealed effect, the share named and sized within 15 %.

Run: ``.venv/bin/python bench/bench_blind.py [N_SEEDS [EFFECT ...]]`` (default 10 seeds of every
effect, seeds 100..; about 20 s per case). ``BLIND_FIRST_SEED=200`` starts elsewhere, for fresh cases.
Prints one line per case and a table of pass rates per effect (target: at least 90 %).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from refbike.diagnosis.blind import BLIND_CASES, blind_case
from refbike.dynamics.parameters import load_parameter_set

PLANT = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "sbw-thesis-2024" / "plant.json"


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    nominal = load_parameter_set(PLANT)
    names = sys.argv[2:] or list(BLIND_CASES)
    unknown = sorted(set(names) - set(BLIND_CASES))
    if unknown:
        raise SystemExit(f"unknown effect(s) {unknown}; known: {', '.join(BLIND_CASES)}")
    rates = {}
    for name in names:
        passed = 0
        first = int(os.environ.get("BLIND_FIRST_SEED", "100"))
        for seed in range(first, first + n):
            t0 = time.perf_counter()
            r = blind_case(name, seed, nominal)
            passed += r.passed
            top = " + ".join(f"{e['effect']}{e['parameters']}" for e in r.top_effects)
            print(f"{name:26s} seed {seed}: {'ok  ' if r.passed else 'FAIL'} truth {r.truth_parameters} -> {r.verdict}: "
                  f"{top} (size error {r.magnitude_error:.1%}, {time.perf_counter() - t0:.0f} s)", flush=True)
        rates[name] = passed / n
    print("\nper effect: share passed (target >= 90 %)")
    for name, rate in rates.items():
        print(f"  {name:26s} {rate:6.0%}")


if __name__ == "__main__":
    main()
