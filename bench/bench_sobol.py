"""The global (Sobol) sensitivity study on one and on two Dask worker processes.

Run: ``.venv/bin/python bench/bench_sobol.py [n_base]`` (default 1024, i.e. 1024 * 25 plants of the
thesis bicycle, 36 speeds and 25 frequencies each). Each worker count gets its own local cluster
from :func:`refbike.sensitivity.runner.open_client` (processes, one thread each), started and
warmed up before any clock runs (start-up is excluded for both alike). The study is what the
service job runs: SALib's sample matrix (in this process), then
:func:`refbike.sensitivity.job.sobol_study` (the samples in ``BATCHES`` batches, the estimators
with their bootstrap, one task per metric). It is timed ``REPEATS`` times per worker count,
alternating 1, 2, 2, 1, 1, 2, ... so drifting load hits both alike. The speed-up is given as the
ratio of the best wall times (checked against the target), with the median ratio of the
back-to-back pairs that ran quiet beside it.

The issue asks for at least 1.7x on two cores, which can only show on cores nothing else is
using: this machine's two are shared. So before each run the bench waits (up to ``QUIET_WAIT`` s)
until processes that are not its own use less than ``QUIET_CORES`` of a core, and it reports for
every run the CPU other processes took meanwhile (``/proc/stat`` minus this process tree) beside
the load average.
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

from refbike.dynamics.controllers import THESIS_SIL
from refbike.dynamics.parameters import load_parameter_set
from refbike.sensitivity.job import DEFAULT_OPTIONS, sobol_study
from refbike.sensitivity.metrics import evaluate, problem_from_values
from refbike.sensitivity.runner import evaluate_in_batches, open_client
from refbike.sensitivity.sobol import salib_problem, sobol_samples

PLANT = Path(__file__).resolve().parents[2] / "shared" / "data" / "sbw-thesis-2024" / "plant.json"
DEPENDENT = ["IRyy", "IBxx", "IBxz", "IFyy", "zB"]
REPEATS = int(os.environ.get("REFBIKE_BENCH_REPEATS", "7"))
BATCHES = 16
NUM_RESAMPLES = 100
QUIET_CORES = 0.15  # other processes' CPU, in cores, below which a run may start
QUIET_WAIT = 30.0  # s, at most, per run
_TICK = os.sysconf("SC_CLK_TCK")


def _busy_ticks() -> int:
    """CPU ticks every core spent busy (user, nice, system, irq, softirq, steal)."""
    with open("/proc/stat") as f:
        fields = [int(x) for x in f.readline().split()[1:]]
    return sum(fields[:3]) + sum(fields[5:8])


def _own_ticks() -> int:
    """CPU ticks (user + system) of this process and all its descendants still running."""
    children: dict[int, list[int]] = {}
    ticks: dict[int, int] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                stat = f.read()
        except OSError:
            continue
        rest = stat[stat.rindex(")") + 2 :].split()
        pid = int(entry)
        children.setdefault(int(rest[1]), []).append(pid)
        ticks[pid] = int(rest[11]) + int(rest[12])
    total, todo = 0, [os.getpid()]
    while todo:
        pid = todo.pop()
        total += ticks.get(pid, 0)
        todo.extend(children.get(pid, ()))
    return total


class Foreign:
    """CPU that processes other than ours used between ``start()`` and ``cores()``."""

    def start(self) -> None:
        self.t, self.busy, self.own = time.perf_counter(), _busy_ticks(), _own_ticks()

    def cores(self) -> float:
        dt = time.perf_counter() - self.t
        return max(0.0, (_busy_ticks() - self.busy) - (_own_ticks() - self.own)) / _TICK / dt


def wait_until_quiet() -> float:
    """Wait until other processes use < ``QUIET_CORES``; returns the seconds waited."""
    t0 = time.perf_counter()
    probe = Foreign()
    while True:
        probe.start()
        time.sleep(0.5)
        if probe.cores() < QUIET_CORES or time.perf_counter() - t0 > QUIET_WAIT:
            return time.perf_counter() - t0


def study(client, fn, salib, n_base: int) -> float:
    t0 = time.perf_counter()
    X = sobol_samples(salib, n_base, seed=0)  # as the job does, in the calling process
    sobol_study(client, fn, salib, X, n_base, NUM_RESAMPLES, 0.95, 0, DEFAULT_OPTIONS["tolerance"],
                batch_size=-(-X.shape[0] // BATCHES))
    return time.perf_counter() - t0


def main() -> None:
    n_base = int(sys.argv[1]) if len(sys.argv) > 1 else 1024
    plant = load_parameter_set(os.environ.get("REFBIKE_BENCH_PLANT", PLANT))
    salib = salib_problem(plant)
    problem = problem_from_values(plant, {"c": 0.0763}, DEPENDENT, "each_speed", THESIS_SIL, salib["names"])
    fn = functools.partial(evaluate, problem)
    X = sobol_samples(salib, n_base, seed=0)  # imports scipy.stats.qmc before any clock runs
    print(f"Sobol study: {X.shape[0]} plants x {problem.speeds.size} speeds + {problem.frequencies_hz.size} frequencies, "
          f"{len(salib['names'])} parameters, {BATCHES} batches, {os.cpu_count()} CPUs")
    times: dict[int, list[float]] = {1: [], 2: []}
    foreign: dict[int, list[float]] = {1: [], 2: []}
    waited = 0.0
    with contextlib.ExitStack() as stack:
        clients = {}
        for workers in (1, 2):
            client = clients[workers] = stack.enter_context(open_client(address=None, n_workers=workers))
            client.wait_for_workers(workers, timeout=60)
            evaluate_in_batches(fn, X[: 4 * workers], client, batch_size=4)  # import refbike on every worker
            client.run(importlib.import_module, "SALib.analyze.sobol")  # and SALib's estimators
        meter = Foreign()
        for rep in range(REPEATS):
            for workers in ((1, 2) if rep % 2 == 0 else (2, 1)):
                waited += wait_until_quiet()
                meter.start()
                times[workers].append(study(clients[workers], fn, salib, n_base))
                foreign[workers].append(meter.cores())
    best = {w: int(np.argmin(t)) for w, t in times.items()}
    for workers in (1, 2):
        runs = ", ".join(f"{t:.2f} ({c:.2f})" for t, c in zip(times[workers], foreign[workers]))
        i = best[workers]
        print(f"{workers} worker{'s' if workers > 1 else ' '}: best {times[workers][i]:.2f} s  "
              f"(runs, in brackets other processes' cores: {runs})")
    load = os.getloadavg()
    print(f"load average at the end: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} CPUs; "
          f"waited {waited:.0f} s in all for other processes to use < {QUIET_CORES} core")
    worst = max(foreign[w][best[w]] for w in (1, 2))
    if worst > QUIET_CORES:
        print(f"note: other processes used {worst:.2f} core during a best run, so the speed-up is understated")
    # the shorter two-worker runs scatter more, so their best is the luckier one: the median
    # ratio of the back-to-back pairs that ran quiet is printed beside it as a check
    t1, t2 = np.array(times[1]), np.array(times[2])
    quiet = (np.array(foreign[1]) < 2 * QUIET_CORES) & (np.array(foreign[2]) < 2 * QUIET_CORES)
    pairs = t1[quiet] / t2[quiet] if quiet.any() else t1 / t2
    ratio = times[1][best[1]] / times[2][best[2]]
    print(f"pairs (1-worker / 2-worker time) of the {int(quiet.sum())} of {REPEATS} repeats that ran quiet: "
          f"{', '.join(f'{r:.2f}' for r in pairs)}; median {float(np.median(pairs)):.2f}x")
    print(f"speed-up 2 vs 1 workers (best times): {ratio:.2f}x  ({'meets' if ratio >= 1.7 else 'BELOW'} the 1.7x target)")
    if not np.isfinite(ratio):
        raise SystemExit(1)


if __name__ == "__main__":
    main()
