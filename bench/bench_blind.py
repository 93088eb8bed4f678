"""Blind-suite rates: N seeds per concealed effect, the share named and sized within 15 %.

Run: ``.venv/bin/python bench/bench_blind.py [--workers W [W ...]] [--tier uncertainty [--scale F]] [N_SEEDS [EFFECT ...]]``
(``--tier uncertainty``: every bicycle first drawn within F x its stated uncertainty, default F = 1,
and concealed too; "none" then passes with ``within_parameter_uncertainty`` or
``no_significant_mismatch`` and no named effect, issue 19). Default 10 seeds
of every effect, seeds 100..; about 20 s per case on one core). ``BLIND_FIRST_SEED=200`` starts
elsewhere, for fresh cases. With ``--workers W`` the cases run as tasks on a local Dask cluster of
W worker processes (the cluster the sensitivity studies and the diagnosis use; 0: in this
process). Prints one line per case, a table of pass rates per effect (target: at least 90 %)
and the wall time. Several W (``--workers 1 2``) run the same cases once on each, one after the
other, and print the time ratio of the last to the first (issue 18's target: 2 workers at most
0.6x the time of 1) and whether every case gave the same result.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from refbike.diagnosis.blind import BLIND_CASES, BlindResult, blind_case
from refbike.dynamics.parameters import ParameterSet, load_parameter_set
from refbike.sensitivity.runner import open_client

PLANT = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "sbw-thesis-2024" / "plant.json"


def _timed_case(name: str, seed: int, nominal: ParameterSet, scale: float = 0.0) -> tuple[BlindResult, float]:
    t0 = time.perf_counter()
    return blind_case(name, seed, nominal, uncertainty_scale=scale), time.perf_counter() - t0


def _line(name: str, seed: int, r: BlindResult, seconds: float) -> str:
    top = " + ".join(f"{e['effect']}{e['parameters']}" for e in r.top_effects)
    return (f"{name:26s} seed {seed}: {'ok  ' if r.passed else 'FAIL'} truth {r.truth_parameters} -> {r.verdict}: "
            f"{top} (size error {r.magnitude_error:.1%}, {seconds:.0f} s)"
            + (f" [bicycle drawn: {_drawn(r)}]" if r.drawn else ""))


def _drawn(r: BlindResult) -> str:
    return ", ".join(f"{k} {v:.4g}" for k, v in r.drawn.items())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, nargs="+", default=[0],
                        help="Dask worker processes (0: in this process); several: the same cases on each")
    parser.add_argument("--tier", choices=("standard", "uncertainty"), default="standard",
                        help="uncertainty: each bicycle drawn within its stated uncertainty first")
    parser.add_argument("--scale", type=float, default=1.0, help="uncertainty tier: share of the stated uncertainty drawn within")
    parser.add_argument("n_seeds", type=int, nargs="?", default=10)
    parser.add_argument("effects", nargs="*")
    args = parser.parse_args()
    nominal = load_parameter_set(PLANT)
    names = args.effects or list(BLIND_CASES)
    unknown = sorted(set(names) - set(BLIND_CASES))
    if unknown:
        raise SystemExit(f"unknown effect(s) {unknown}; known: {', '.join(BLIND_CASES)}")
    first = int(os.environ.get("BLIND_FIRST_SEED", "100"))
    scale = args.scale if args.tier == "uncertainty" else 0.0
    cases = [(name, seed) for name in names for seed in range(first, first + args.n_seeds)]
    runs: dict[int, tuple[list[BlindResult], float]] = {}
    for workers in args.workers:
        if len(args.workers) > 1:
            print(f"--- {workers or 'no'} Dask worker(s)", flush=True)
        runs[workers] = _run(cases, nominal, scale, workers)
    results = runs[args.workers[-1]][0]
    tier = f"uncertainty tier, bicycles drawn within {scale:g} x the stated uncertainty" if scale else "standard tier"
    print(f"\nper effect: share passed (target >= 90 %; {tier})")
    for name in names:
        mine = [r for (n, _), r in zip(cases, results) if n == name]
        verdicts = ", ".join(f"{v} {sum(r.verdict == v for r in mine)}" for v in sorted({r.verdict for r in mine}))
        print(f"  {name:26s} {sum(r.passed for r in mine) / len(mine):6.0%}   ({verdicts})")
    for workers, (_, seconds) in runs.items():
        print(f"{len(cases)} cases in {seconds:.0f} s on {workers or 'no'} Dask worker(s)")
    if len(runs) > 1:
        first, last = args.workers[0], args.workers[-1]
        same = all(_outcome(a) == _outcome(b) for rs, _ in runs.values() for a, b in zip(runs[first][0], rs))
        print(f"time {last or 'no'} / {first or 'no'} workers: {runs[last][1] / runs[first][1]:.2f} (target <= 0.6); "
              f"identical results: {same}")
    print(f"load {os.getloadavg()[0]:.1f} at the end")


def _outcome(r: BlindResult) -> tuple:
    """What a case found, for comparing runs: verdict, named effects with their values (6 significant
    digits: two processes' fits differ in the last bits), size error."""
    effects = tuple((e["effect"], tuple((k, float(f"{v:.6g}")) for k, v in sorted(e["parameters"].items())))
                    for e in r.top_effects)
    return (r.passed, r.verdict, effects, round(r.magnitude_error, 6))


def _run(cases: list[tuple[str, int]], nominal: ParameterSet, scale: float, workers: int) -> tuple[list[BlindResult], float]:
    """Every case, in order, on ``workers`` Dask worker processes (0: here); results and wall time, s."""
    t0 = time.perf_counter()
    results = []
    if workers:
        with open_client(n_workers=workers) as client:
            futures = [client.submit(_timed_case, name, seed, nominal, scale, pure=False) for name, seed in cases]
            for (name, seed), fut in zip(cases, futures):  # in order: the lines read as without workers
                r, seconds = fut.result()
                print(_line(name, seed, r, seconds), flush=True)
                results.append(r)
    else:
        for name, seed in cases:
            r, seconds = _timed_case(name, seed, nominal, scale)
            print(_line(name, seed, r, seconds), flush=True)
            results.append(r)
    return results, time.perf_counter() - t0


if __name__ == "__main__":
    main()
