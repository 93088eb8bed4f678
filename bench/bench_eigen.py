"""Mode-labelled eigenvalues for 10,000 speeds: RefBike vs BicycleParameters, side by side.

Run: ``make bench`` or ``.venv/bin/python bench/bench_eigen.py`` (needs the ``bench`` extra:
``pip install -e '.[bench]'``). Prints the best-of-N wall time of each and the ratio. RefBike's
time includes mode tracking, labels and critical-speed root finding; BicycleParameters' is its
``Meijaard2007Model.calc_eigen`` (eigenvalues and eigenvectors per speed, no labels).
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np

from refbike.dynamics.modes import eigen_sweep
from refbike.dynamics.parameters import ParameterSet

BENCHMARK = dict(
    w=1.02, c=0.08, lam=math.pi / 10, g=9.81, rR=0.3, mR=2.0, IRxx=0.0603, IRyy=0.12,
    xB=0.3, zB=-0.9, mB=85.0, IBxx=9.2, IBxz=2.4, IByy=11.0, IBzz=2.8,
    xH=0.9, zH=-0.7, mH=4.0, IHxx=0.05892, IHxz=-0.00756, IHyy=0.06, IHzz=0.00708,
    rF=0.35, mF=3.0, IFxx=0.1405, IFyy=0.28,
)
N_SPEEDS = 10_000
REPEATS = 5


def best_time(fn) -> tuple[float, float]:
    times = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times), statistics.median(times)


def main() -> None:
    from bicycleparameters.models import Meijaard2007Model
    from bicycleparameters.parameter_sets import Meijaard2007ParameterSet

    speeds = np.linspace(0.0, 10.0, N_SPEEDS)
    params = ParameterSet(values=BENCHMARK)
    bp_model = Meijaard2007Model(Meijaard2007ParameterSet({**BENCHMARK, "v": 5.0}, False))

    ours = eigen_sweep(params, speeds)
    theirs, _ = bp_model.calc_eigen(v=speeds)
    # same eigenvalues (as sets) before timing anything
    diff = np.max(np.abs(np.sort_complex(ours.eigenvalues) - np.sort_complex(theirs)))
    assert diff < 1e-9, f"eigenvalues disagree by {diff}"

    t_ours, m_ours = best_time(lambda: eigen_sweep(params, speeds))
    t_bp, m_bp = best_time(lambda: bp_model.calc_eigen(v=speeds))
    print(f"speeds: {N_SPEEDS}, repeats: {REPEATS}, max |eigenvalue difference|: {diff:.2e}")
    print(f"refbike eigen_sweep (tracked, labelled, critical speeds): best {t_ours * 1e3:8.1f} ms, median {m_ours * 1e3:8.1f} ms")
    print(f"BicycleParameters calc_eigen (unlabelled):                best {t_bp * 1e3:8.1f} ms, median {m_bp * 1e3:8.1f} ms")
    print(f"speed-up (BicycleParameters / RefBike, best of {REPEATS}): {t_bp / t_ours:.1f}x (target >= 10x)")


if __name__ == "__main__":
    main()
