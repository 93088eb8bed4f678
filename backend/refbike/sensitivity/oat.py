"""The thesis's one-at-a-time sensitivity of the match (Chapter 4-1-1, Appendix B).

Each parameter in turn is moved over its measurement uncertainty (all others nominal), the
controller designed for the nominal plant is applied to that true plant, and the eigenvalue and
Bode errors of :mod:`refbike.sensitivity.metrics` are recorded. Three summaries per parameter and
metric, one per figure of the thesis:

- ``slope`` (Figure 4-1): error per unit change of the parameter, the least-squares slope of
  error against ``|deviation|`` through the origin over the uncertainty range;
- ``error_20pct`` (Figure 4-2): the larger error of the two 20 % perturbations of the value;
- ``max_error`` (Figure 4-3): the largest error within the uncertainty range, the figure the
  thesis reads as "which measurement errors spoil the match".

The sample matrix is built here and evaluated by :mod:`refbike.sensitivity.runner`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from refbike.dynamics.parameters import ParameterSet
from refbike.sensitivity.metrics import METRICS

__all__ = ["OatDesign", "OatResult", "oat_design", "oat_result", "ranking"]


@dataclass(frozen=True)
class OatDesign:
    """Rows to evaluate for a one-at-a-time study.

    Attributes
    ----------
    names : tuple of str
        The perturbed parameters (columns of ``X``).
    nominal : ndarray, shape (d,)
        Nominal values, SI units.
    minus, plus : ndarray, shape (d,)
        Uncertainty magnitudes below and above the value, SI units.
    deviations : ndarray, shape (d, k)
        The grid of deviations from nominal per parameter (``-minus .. +plus``), SI units.
    X : ndarray, shape (d * (k + 2), d)
        Parameter ``i``'s ``k`` grid rows, then its two 20 % rows (``-20 %``, ``+20 %``).
    """

    names: tuple[str, ...]
    nominal: NDArray[np.float64]
    minus: NDArray[np.float64]
    plus: NDArray[np.float64]
    deviations: NDArray[np.float64]
    X: NDArray[np.float64]

    @property
    def points(self) -> int:
        return self.deviations.shape[1]


def oat_design(params: ParameterSet, names: Sequence[str] | None = None, points: int = 21) -> OatDesign:
    """Build the one-at-a-time rows over each parameter's uncertainty.

    Parameters
    ----------
    params : ParameterSet
        Nominal plant with ``uncertainty`` ``{name: (minus, plus)}``.
    names : sequence of str, optional
        Parameters to perturb; default every parameter with a non-zero uncertainty.
    points : int
        Grid points per parameter over ``[value - minus, value + plus]`` (nominal included).

    Returns
    -------
    OatDesign
    """
    if names is None:
        names = [n for n, (m, p) in params.uncertainty.items() if m + p > 0 and n != "g"]
    names = tuple(names)
    if not names:
        raise ValueError("names: no parameter has an uncertainty to perturb")
    missing = [n for n in names if n not in params.uncertainty]
    if missing:
        raise ValueError(f"names: {', '.join(missing)} have no uncertainty")
    if points < 3:
        raise ValueError(f"points: need at least 3, got {points}")
    nominal = np.array([params[n] for n in names])
    minus = np.array([params.uncertainty[n][0] for n in names])
    plus = np.array([params.uncertainty[n][1] for n in names])
    # half the points on each side, so the error is seen at both ends and near nominal
    half = (points - 1) // 2
    t = np.linspace(0.0, 1.0, half + 1)[1:]
    dev = np.concatenate([-(minus[:, None] * t[::-1]), np.zeros((len(names), 1)), plus[:, None] * t], axis=1)
    d, k = len(names), dev.shape[1]
    rows = np.tile(nominal, (d, k + 2, 1))
    for i in range(d):
        rows[i, :k, i] += dev[i]
        rows[i, k, i] *= 0.8
        rows[i, k + 1, i] *= 1.2
    return OatDesign(names, nominal, minus, plus, dev, rows.reshape(d * (k + 2), d))


@dataclass(frozen=True)
class OatResult:
    """One-at-a-time errors and their three summaries.

    Attributes
    ----------
    names : tuple of str
    metrics : tuple of str
        ``("eigenvalue_error", "bode_error")`` (1/s, dB).
    deviations : ndarray, shape (d, k)
        SI units of each parameter.
    errors : ndarray, shape (d, k, 2)
        Error at each deviation.
    slope : ndarray, shape (d, 2)
        Error per unit change of the parameter (1/s or dB per SI unit).
    error_20pct : ndarray, shape (d, 2)
    max_error : ndarray, shape (d, 2)
    nominal, minus, plus : ndarray, shape (d,)
    """

    names: tuple[str, ...]
    metrics: tuple[str, ...]
    deviations: NDArray[np.float64]
    errors: NDArray[np.float64]
    slope: NDArray[np.float64]
    error_20pct: NDArray[np.float64]
    max_error: NDArray[np.float64]
    nominal: NDArray[np.float64]
    minus: NDArray[np.float64]
    plus: NDArray[np.float64]

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict, one entry per parameter (NaN as None)."""
        def clean(a: NDArray[np.float64]) -> Any:
            return [None if not np.isfinite(x) else float(x) for x in np.ravel(a)] if np.ndim(a) else (None if not np.isfinite(a) else float(a))

        params = []
        for i, name in enumerate(self.names):
            entry: dict[str, Any] = {
                "name": name,
                "nominal": float(self.nominal[i]),
                "uncertainty": [float(self.minus[i]), float(self.plus[i])],
                "deviations": clean(self.deviations[i]),
            }
            for j, metric in enumerate(self.metrics):
                entry[metric] = {
                    "errors": clean(self.errors[i, :, j]),
                    "slope": clean(self.slope[i, j]),
                    "error_20pct": clean(self.error_20pct[i, j]),
                    "max_error": clean(self.max_error[i, j]),
                }
            params.append(entry)
        return {
            "metrics": {m: u for m, u in METRICS},
            "parameters": params,
            "ranking": {m: ranking(self, m) for m in self.metrics},
        }


def oat_result(design: OatDesign, Y: NDArray[np.float64]) -> OatResult:
    """Summarise the evaluated rows of :func:`oat_design` (``Y`` shape (rows, 2)).

    Returns
    -------
    OatResult
    """
    d, k = len(design.names), design.points
    Y = np.asarray(Y, dtype=float).reshape(d, k + 2, -1)
    errors, twenty = Y[:, :k], Y[:, k:]
    dev = np.abs(design.deviations)[..., None]
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = np.nansum(dev * errors, axis=1) / np.sum(dev**2, axis=1)
    return OatResult(
        names=design.names,
        metrics=tuple(m for m, _ in METRICS),
        deviations=design.deviations,
        errors=errors,
        slope=slope,
        error_20pct=np.nanmax(twenty, axis=1),
        max_error=np.nanmax(errors, axis=1),
        nominal=design.nominal,
        minus=design.minus,
        plus=design.plus,
    )


def ranking(result: OatResult, metric: str = "eigenvalue_error", by: str = "max_error") -> list[dict[str, Any]]:
    """Parameters ordered from most to least harmful.

    Parameters
    ----------
    result : OatResult
    metric : {"eigenvalue_error", "bode_error"}
    by : {"max_error", "error_20pct", "slope"}
        Which figure's summary to sort by (4-3, 4-2, 4-1).

    Returns
    -------
    list of dict
        ``{"name", "value"}``, largest first.
    """
    if metric not in result.metrics:
        raise ValueError(f"metric: one of {', '.join(result.metrics)}, got {metric!r}")
    if by not in ("max_error", "error_20pct", "slope"):
        raise ValueError(f"by: one of max_error, error_20pct, slope, got {by!r}")
    values = getattr(result, by)[:, result.metrics.index(metric)]
    order = np.argsort(-np.nan_to_num(values, nan=-np.inf), kind="stable")
    return [{"name": result.names[i], "value": float(values[i])} for i in order]
