"""Variance-based global sensitivity: Sobol indices over all uncertain parameters at once.

The thesis named this as the missing piece (Chapter 5): one-at-a-time moves cannot see
parameters acting together. Sampling (Saltelli's scheme on a scrambled Sobol sequence) and the
estimators of first-order and total indices with bootstrap confidence intervals are SALib's; this
module only states the problem (each parameter uniform over its measurement uncertainty), builds
the sample matrix and reads SALib's answer into plain values.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from refbike.dynamics.parameters import ParameterSet

__all__ = ["SobolIndices", "salib_problem", "sobol_samples", "sobol_indices", "sobol_indices_dict", "sobol_indices_on", "base_rows"]


def salib_problem(params: ParameterSet, names: Sequence[str] | None = None) -> dict[str, Any]:
    """SALib problem: each parameter uniform on ``[value - minus, value + plus]``.

    Parameters
    ----------
    params : ParameterSet
        Nominal plant with uncertainties.
    names : sequence of str, optional
        Default every parameter with a non-zero uncertainty (``g`` never).

    Returns
    -------
    dict
        ``{"num_vars", "names", "bounds"}`` (bounds in SI units).
    """
    if names is None:
        names = [n for n, (m, p) in params.uncertainty.items() if m + p > 0 and n != "g"]
    names = list(names)
    if not names:
        raise ValueError("names: no parameter has an uncertainty to sample")
    bounds = []
    for n in names:
        lo, hi = params.bounds(n)
        if not hi > lo:
            raise ValueError(f"uncertainty.{n}: needs a non-zero range to be sampled")
        bounds.append([lo, hi])
    return {"num_vars": len(names), "names": names, "bounds": bounds}


def sobol_samples(problem: dict[str, Any], n_base: int, seed: int | None = 0) -> NDArray[np.float64]:
    """Saltelli sample matrix for first and total indices (no second order), as SALib's.

    Parameters
    ----------
    problem : dict
        A SALib problem.
    n_base : int
        Base sample size N, a power of two; the matrix has ``N * (d + 2)`` rows.
    seed : int, optional
        Scrambling seed.

    Returns
    -------
    ndarray, shape (N * (d + 2), d)
    """
    from SALib.util import scale_samples
    from scipy.stats import qmc

    if n_base < 2 or n_base & (n_base - 1):
        raise ValueError(f"n_base: must be a power of two >= 2, got {n_base}")
    if problem.get("groups") is not None:
        raise ValueError("problem: groups are not supported")
    # SALib's sobol.sample(calc_second_order=False) builds this matrix in Python loops over
    # rows and columns (0.1 s for N = 1024, d = 23, serial before the batches); these are the same
    # numbers from the same scrambled sequence, block i = [A_i, AB_i^1 .. AB_i^d, B_i]
    d = int(problem["num_vars"])
    base = qmc.Sobol(d=2 * d, scramble=True, seed=seed).random(n_base)
    A, B = base[:, :d], base[:, d:]
    blocks = np.repeat(A[:, None, :], d + 2, axis=1)  # (N, d + 2, d)
    k = np.arange(d)
    blocks[:, 1 + k, k] = B
    blocks[:, d + 1] = B
    return np.asarray(scale_samples(blocks.reshape(-1, d), dict(problem)))


def base_rows(n_rows: int, num_vars: int) -> NDArray[np.intp]:
    """Indices of the A and B rows of a Saltelli matrix: 2N independent draws from the inputs."""
    block = num_vars + 2
    starts = np.arange(0, n_rows, block)
    return np.concatenate([starts, starts + block - 1])


@dataclass(frozen=True)
class SobolIndices:
    """First-order and total Sobol indices of one output, with confidence half-widths.

    Attributes
    ----------
    names : tuple of str
    S1, S1_conf, ST, ST_conf : ndarray, shape (d,)
        Indices (dimensionless, fractions of the output variance) and the half-width of their
        bootstrap confidence interval at ``conf_level``.
    conf_level : float
    variance : float
        Output variance over the base rows (output unit squared).
    """

    names: tuple[str, ...]
    S1: NDArray[np.float64]
    S1_conf: NDArray[np.float64]
    ST: NDArray[np.float64]
    ST_conf: NDArray[np.float64]
    conf_level: float
    variance: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-able: per parameter ``S1``, ``S1_conf``, ``ST``, ``ST_conf``, sorted by ``ST``."""
        order = np.argsort(-self.ST, kind="stable")
        return {
            "conf_level": self.conf_level,
            "variance": self.variance,
            "parameters": [
                {"name": self.names[i], "S1": float(self.S1[i]), "S1_conf": float(self.S1_conf[i]),
                 "ST": float(self.ST[i]), "ST_conf": float(self.ST_conf[i])}
                for i in order
            ],
        }


def sobol_indices(
    problem: dict[str, Any],
    Y: NDArray[np.float64],
    num_resamples: int = 200,
    conf_level: float = 0.95,
    seed: int | None = 0,
) -> SobolIndices:
    """First and total indices of one output from SALib's estimators.

    Parameters
    ----------
    problem : dict
        The SALib problem the samples came from.
    Y : ndarray, shape (N * (d + 2),)
        Output at each row of :func:`sobol_samples`.
    num_resamples : int
        Bootstrap resamples for the confidence intervals.
    conf_level : float
        Confidence level of the intervals (0..1).
    seed : int, optional
        Bootstrap seed.

    Returns
    -------
    SobolIndices

    Raises
    ------
    ValueError
        If any output is not finite (the estimators need every row).
    """
    from SALib.analyze import sobol as sobol_analyzer

    Y = np.asarray(Y, dtype=float).reshape(-1)
    bad = int(np.count_nonzero(~np.isfinite(Y)))
    if bad:
        raise ValueError(f"{bad} of {Y.size} samples gave no finite output; narrow the uncertainty ranges")
    res = sobol_analyzer.analyze(
        problem, Y, calc_second_order=False, num_resamples=num_resamples, conf_level=conf_level,
        print_to_console=False, seed=seed,
    )
    return SobolIndices(
        names=tuple(problem["names"]),
        S1=np.asarray(res["S1"], dtype=float),
        S1_conf=np.asarray(res["S1_conf"], dtype=float),
        ST=np.asarray(res["ST"], dtype=float),
        ST_conf=np.asarray(res["ST_conf"], dtype=float),
        conf_level=float(conf_level),
        variance=float(np.var(Y[base_rows(Y.size, problem["num_vars"])])),
    )


def sobol_indices_dict(
    problem: dict[str, Any],
    Y: NDArray[np.float64],
    num_resamples: int = 200,
    conf_level: float = 0.95,
    seed: int | None = 0,
) -> dict[str, Any]:
    """:func:`sobol_indices` as its JSON-able dict, or ``{"error": message}`` when it cannot be had."""
    try:
        return sobol_indices(problem, Y, num_resamples, conf_level, seed).to_dict()
    except ValueError as exc:
        return {"error": str(exc)}


def sobol_indices_on(
    client: Any,
    problem: dict[str, Any],
    Y: NDArray[np.float64],
    num_resamples: int = 200,
    conf_level: float = 0.95,
    seed: int | None = 0,
) -> list[dict[str, Any]]:
    """:func:`sobol_indices_dict` of every column of ``Y`` (S, m), one Dask task per column.

    The bootstrap of each output runs on a worker, so with two outputs and two workers the
    estimators run side by side instead of one after the other in the calling process (they
    were the serial part of a study, which limits the speed-up from a second worker).
    """
    Y = np.asarray(Y, dtype=float).reshape(Y.shape[0], -1)
    columns = [np.ascontiguousarray(Y[:, j]) for j in range(Y.shape[1])]
    n = len(columns)
    futures = client.map(sobol_indices_dict, [problem] * n, columns, [num_resamples] * n, [conf_level] * n, [seed] * n, pure=False)
    return client.gather(futures)
