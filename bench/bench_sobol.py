"""The global (Sobol) sensitivity study on one and on two Dask worker processes.

Run: ``.venv/bin/python bench/bench_sobol.py [n_base]`` (default 1024, i.e. 1024 * 25 plants of the
thesis bicycle, 36 speeds and 25 frequencies each). Each worker count gets its own local cluster
of processes (one thread each); the cluster is started and warmed up before the clock runs, then
the study (sample evaluation in batches plus SALib's estimators for both metrics, one task per
metric as the job runs them) is timed ``REPEATS`` times, alternating between the two clusters.
Prints the best wall time for each and the speed-up. The issue asks for at least 1.7x on two
cores; it can only show that on cores nothing else is using, so the load average is printed when
it exceeds the CPU count.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import os
import sys
import time
from pathlib import Path

import numpy as np

from refbike.dynamics.controllers import SilController
from refbike.dynamics.parameters import load_parameter_set
from refbike.sensitivity.metrics import evaluate, problem_from_values
from refbike.sensitivity.runner import evaluate_in_batches, open_client
from refbike.sensitivity.sobol import salib_problem, sobol_indices_on, sobol_samples

PLANT = Path(__file__).resolve().parents[2] / "shared" / "data" / "sbw-thesis-2024" / "plant.json"
DEPENDENT = ["IRyy", "IBxx", "IBxz", "IFyy", "zB"]
REPEATS = 5
BATCHES = 16


def study(client, fn, salib, X) -> float:
    t0 = time.perf_counter()
    Y = evaluate_in_batches(fn, X, client, batch_size=-(-X.shape[0] // BATCHES))
    sobol_indices_on(client, salib, Y, num_resamples=100, seed=0)  # as the job does: one task per metric
    return time.perf_counter() - t0


def main() -> None:
    n_base = int(sys.argv[1]) if len(sys.argv) > 1 else 1024
    plant = load_parameter_set(os.environ.get("REFBIKE_BENCH_PLANT", PLANT))
    salib = salib_problem(plant)
    problem = problem_from_values(plant, {"c": 0.0763}, DEPENDENT, "each_speed", SilController(), salib["names"])
    fn = functools.partial(evaluate, problem)
    X = sobol_samples(salib, n_base, seed=0)
    print(f"Sobol study: {X.shape[0]} plants x {problem.speeds.size} speeds + {problem.frequencies_hz.size} frequencies, "
          f"{len(salib['names'])} parameters, {BATCHES} batches, {os.cpu_count()} CPUs")
    # both clusters stay up (idle workers cost nothing) and the runs alternate 1, 2, 1, 2, ..., so
    # a load that comes and goes from other processes hits both worker counts alike
    times: dict[int, list[float]] = {1: [], 2: []}
    with contextlib.ExitStack() as stack:
        clients = {}
        for workers in (1, 2):
            client = clients[workers] = stack.enter_context(open_client(address=None, n_workers=workers))
            client.wait_for_workers(workers, timeout=60)
            evaluate_in_batches(fn, X[: 4 * workers], client, batch_size=4)  # import refbike on every worker
            client.run(importlib.import_module, "SALib.analyze.sobol")  # and SALib's estimators
        for _ in range(REPEATS):
            for workers in (1, 2):
                times[workers].append(study(clients[workers], fn, salib, X))
    best = {w: min(t) for w, t in times.items()}
    for workers in (1, 2):
        print(f"{workers} worker{'s' if workers > 1 else ' '}: best {best[workers]:.2f} s  (runs: {', '.join(f'{t:.2f}' for t in times[workers])})")
    load = os.getloadavg()[0]
    print(f"load average (1 min) at the end: {load:.2f} on {os.cpu_count()} CPUs")
    if load > (os.cpu_count() or 1):
        print(f"note: load average {load:.1f} on {os.cpu_count()} CPUs: other processes share the cores, so the speed-up is understated")
    ratio = best[1] / best[2]
    print(f"speed-up 2 vs 1 workers: {ratio:.2f}x  ({'meets' if ratio >= 1.7 else 'BELOW'} the 1.7x target)")
    if not np.isfinite(ratio):
        raise SystemExit(1)


if __name__ == "__main__":
    main()
