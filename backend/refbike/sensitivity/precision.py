"""What measurement precision keeps the match within a chosen tolerance.

From the one-at-a-time curves: for each parameter and metric, the largest deviation on either
side of nominal at which the error stays at or below the tolerance (interpolated on the curve;
beyond the studied range extrapolated along the secant of its last point, which the thesis found
to be linear in ``|deviation|``). That is the precision needed when this parameter is the only
error. With every parameter wrong at once the errors add up; ``budget`` shares the tolerance out
as a root-sum-square over the ``d`` parameters (each gets ``tolerance / sqrt(d)``), the right
scaling for independent errors of random sign and a statement the Sobol samples can check.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from refbike.sensitivity.oat import OatResult

__all__ = ["allowed_deviation", "precision_table", "within_tolerance"]


def _side(dev: NDArray[np.float64], err: NDArray[np.float64], tol: float) -> float:
    """Largest |deviation| with error <= tol on one side (dev >= 0 ascending, err starting at 0)."""
    ok = np.isfinite(err)
    dev, err = dev[ok], err[ok]
    if dev.size < 2 or dev[-1] <= 0:
        return float("nan")
    above = np.nonzero(err > tol)[0]
    if above.size:
        j = int(above[0])
        if j == 0:
            return 0.0
        d0, d1, e0, e1 = dev[j - 1], dev[j], err[j - 1], err[j]
        return float(d0 + (tol - e0) * (d1 - d0) / (e1 - e0))
    if err[-1] <= 0:
        return float("inf")
    return float(dev[-1] * tol / err[-1])


def allowed_deviation(result: OatResult, metric: str, tolerance: float, share: float = 1.0) -> NDArray[np.float64]:
    """Symmetric precision (±, SI units) per parameter that keeps ``metric`` within tolerance.

    Parameters
    ----------
    result : OatResult
    metric : {"eigenvalue_error", "bode_error"}
    tolerance : float
        1/s for the eigenvalue error, dB for the Bode error.
    share : float
        Fraction of the tolerance this parameter may use (1 when it is the only error).

    Returns
    -------
    ndarray, shape (d,)
        The smaller of the two sides' limits; ``inf`` where the error never grows.
    """
    if not tolerance > 0:
        raise ValueError(f"tolerance.{metric}: must be positive, got {tolerance!r}")
    j = result.metrics.index(metric)
    k0 = result.deviations.shape[1] // 2  # the nominal point (see oat_design)
    out = np.empty(len(result.names))
    for i in range(len(result.names)):
        dev, err = result.deviations[i], result.errors[i, :, j]
        up = _side(dev[k0:], err[k0:], tolerance * share)
        down = _side(-dev[k0::-1], err[k0::-1], tolerance * share)
        sides = [x for x in (up, down) if not np.isnan(x)]
        out[i] = min(sides) if sides else np.nan
    return out


def precision_table(result: OatResult, tolerance: Mapping[str, float]) -> dict[str, Any]:
    """Needed precision per parameter for each metric with a tolerance.

    Parameters
    ----------
    result : OatResult
    tolerance : mapping
        ``{"eigenvalue_error": 1/s, "bode_error": dB}``; either may be omitted.

    Returns
    -------
    dict
        ``{"tolerance": {...}, "parameters": [{"name", "uncertainty": [minus, plus],
        "<metric>": {"alone": ±, "budget": ±, "ok_alone": bool, "ok_budget": bool}}]}``, sorted
        by how far the current uncertainty is from the ``budget`` precision (worst first).
    """
    tol = {m: float(t) for m, t in tolerance.items() if t is not None}
    unknown = [m for m in tol if m not in result.metrics]
    if unknown:
        raise ValueError(f"tolerance: unknown metric {unknown[0]!r} (known: {', '.join(result.metrics)})")
    d = len(result.names)
    current = np.maximum(result.minus, result.plus)
    entries = [{"name": n, "uncertainty": [float(result.minus[i]), float(result.plus[i])]} for i, n in enumerate(result.names)]
    worst = np.zeros(d)
    for metric, t in tol.items():
        alone = allowed_deviation(result, metric, t)
        budget = allowed_deviation(result, metric, t, share=1 / np.sqrt(d))
        with np.errstate(divide="ignore", invalid="ignore"):
            worst = np.maximum(worst, np.nan_to_num(current / budget, nan=0.0))
        for i, e in enumerate(entries):
            e[metric] = {
                "alone": _num(alone[i]), "budget": _num(budget[i]),
                "ok_alone": bool(current[i] <= alone[i]), "ok_budget": bool(current[i] <= budget[i]),
            }
    order = np.argsort(-worst, kind="stable")
    return {"tolerance": tol, "combine": "rss: each of the d parameters gets tolerance / sqrt(d)",
            "parameters": [entries[i] for i in order]}


def within_tolerance(Y: NDArray[np.float64], tolerance: Mapping[str, float], metrics: tuple[str, ...]) -> dict[str, Any]:
    """Share of independent draws (all parameters wrong at once) whose error is within tolerance.

    Parameters
    ----------
    Y : ndarray, shape (S, 2)
        Errors of independent draws from the uncertainty ranges (the Sobol base rows).
    tolerance : mapping
        As in :func:`precision_table`.
    metrics : tuple of str
        Column names of ``Y``.

    Returns
    -------
    dict
        Per metric: ``fraction_within`` and the 50/90/95 % quantiles of the error.
    """
    out: dict[str, Any] = {}
    for j, metric in enumerate(metrics):
        col = Y[:, j][np.isfinite(Y[:, j])]
        q = np.quantile(col, [0.5, 0.9, 0.95]) if col.size else [np.nan] * 3
        entry: dict[str, Any] = {"samples": int(col.size), "median": _num(q[0]), "p90": _num(q[1]), "p95": _num(q[2])}
        if tolerance.get(metric) is not None and col.size:
            entry["fraction_within"] = float(np.mean(col <= float(tolerance[metric])))
        out[metric] = entry
    return out


def _num(x: float) -> float | None:
    """JSON-safe number: None for NaN and for infinity (no limit found within or beyond the range)."""
    x = float(x)
    if np.isnan(x):
        return None
    return x if np.isfinite(x) else None
