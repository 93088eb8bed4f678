"""Where the recordings and the model disagree, in plain statements.

Per observable (weave real and imaginary part against speed; lean-rate gain, fork-angle gain,
their ratio and the two phases against frequency; the on-minus-off difference of each) the residuals of a
condition are averaged and standardised by the trial-to-trial scatter (``z = mean / (s / sqrt n)``);
runs of neighbouring conditions with ``|z| >= threshold`` become one statement with its range,
mean size and largest z. Given the spread of the prediction from the plant's stated parameter
uncertainty, each statement also says how significant it is beyond that spread
(``z_with_uncertainty``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .observations import Observations
from .predict import Prediction, phase_residuals

__all__ = ["localise", "Z_THRESHOLD"]

Z_THRESHOLD = 3.0


def _condition_means(keys: list[float], values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ks = np.array(keys)
    uniq = np.unique(np.round(ks, 2))
    means = np.array([values[np.round(ks, 2) == u].mean() for u in uniq])
    counts = np.array([np.sum(np.round(ks, 2) == u) for u in uniq])
    return uniq, means, counts


def _scatter(obs: Observations, name: str) -> float:
    """Trial-to-trial scatter of an observable (rad/s, dB or deg)."""
    if name.endswith("_phase"):
        return obs.phase_scatter
    sc = obs.scatter
    return sc["sigma"] if name == "weave_real" else sc["omega"] if name == "weave_imag" else sc["bode_db"]


def _runs(where: np.ndarray, x: np.ndarray, mean: np.ndarray, z: np.ndarray, observable: str, controller: str,
          unit: str, threshold: float, se: np.ndarray | None = None,
          spread: np.ndarray | None = None) -> list[dict[str, Any]]:
    out = []
    flagged = np.abs(z) >= threshold
    i = 0
    while i < len(x):
        if not flagged[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(x) and flagged[j + 1] and np.sign(z[j + 1]) == np.sign(z[i]):
            j += 1
        span = f"{x[i]:g} {unit}" if i == j else f"{x[i]:g}-{x[j]:g} {unit}"
        k = i + int(np.argmax(np.abs(z[i:j + 1])))
        statement = {"observable": observable, "controller": controller, "where": span,
                     "size": float(np.mean(mean[i:j + 1])), "z": float(z[k])}
        if spread is not None and se is not None:
            zu = mean[i:j + 1] / np.sqrt(se[i:j + 1] ** 2 + spread[i:j + 1] ** 2)
            ku = int(np.argmax(np.abs(zu)))
            statement["parameter_spread"] = float(np.mean(spread[i:j + 1]))
            statement["z_with_uncertainty"] = float(zu[ku])
        out.append(statement)
        i = j + 1
    return out


def _series(obs: Observations, pred: Prediction) -> dict[tuple[str, str], tuple[np.ndarray, np.ndarray, np.ndarray, float]]:
    """Per (controller, observable) the conditions, the mean residual, the count and the scatter
    of one value (the on-minus-off differences under controller ``"mm-sil"``, their scatter per
    condition folded into the mean's standard error by :func:`localise`)."""
    out: dict[tuple[str, str], tuple[np.ndarray, np.ndarray, np.ndarray, float]] = {}
    phases = phase_residuals(obs, pred)
    per_ctl: dict[str, dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
    for ctl in obs.controllers():
        w = [i for i, o in enumerate(obs.weave) if o.controller == ctl]
        b = [i for i, o in enumerate(obs.bode) if o.controller == ctl]
        series: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        if w:
            speeds = [obs.weave[i].speed for i in w]
            series["weave_real"] = _condition_means(speeds, np.array([obs.weave[i].sigma for i in w]) - pred.sigma[w])
            series["weave_imag"] = _condition_means(speeds, np.array([obs.weave[i].omega for i in w]) - pred.omega[w])
        if b:
            freqs = [round(obs.bode[i].frequency_hz * 10) / 10 for i in b]
            lean = np.array([obs.bode[i].lean_rate_db for i in b]) - pred.lean_rate_db[b]
            fork = np.array([obs.bode[i].fork_angle_db for i in b]) - pred.fork_angle_db[b]
            series["lean_rate_gain"] = _condition_means(freqs, lean)
            series["fork_angle_gain"] = _condition_means(freqs, fork)
            series["gain_ratio"] = _condition_means(freqs, lean - fork)
            if phases is not None:
                for name, d in zip(("lean_rate_phase", "fork_angle_phase"), phases):
                    if np.all(np.isfinite(d[b])):
                        series[name] = _condition_means(freqs, d[b])
        per_ctl[ctl] = series
        for name, (x, mean, n) in series.items():
            s = _scatter(obs, name)
            if name == "gain_ratio":
                s = s * np.sqrt(2.0)
            out[(ctl, name)] = (x, mean, n, s)
    if {"sil", "mm"} <= set(per_ctl):
        for name in ("weave_real", "weave_imag", "lean_rate_gain", "fork_angle_gain", "lean_rate_phase", "fork_angle_phase"):
            if name not in per_ctl["sil"] or name not in per_ctl["mm"]:
                continue
            x_off, m_off, n_off = per_ctl["sil"][name]
            x_on, m_on, n_on = per_ctl["mm"][name]
            common = np.intersect1d(x_off, x_on)
            if common.size == 0:
                continue
            io, ii = np.searchsorted(x_off, common), np.searchsorted(x_on, common)
            diff = m_on[ii] - m_off[io]
            # the count that gives the difference's standard error s sqrt(1/n_on + 1/n_off)
            n_eff = 1.0 / (1.0 / n_on[ii] + 1.0 / n_off[io])
            out[("mm-sil", f"{name}_on_minus_off")] = (common, diff, n_eff, _scatter(obs, name))
    return out


def localise(obs: Observations, pred: Prediction, threshold: float = Z_THRESHOLD,
             spread: Sequence[Prediction] = ()) -> list[dict[str, Any]]:
    """Mismatch statements, largest |z| first.

    Parameters
    ----------
    obs : Observations
    pred : Prediction
        The model the recordings are compared with.
    threshold : float
        ``|z|`` from which a condition counts as mismatched.
    spread : sequence of Prediction, optional
        Predictions of the same model with one uncertain plant parameter moved by one stated
        sigma each (linearised, :func:`refbike.diagnosis.uncertainty.parameter_spread`): the
        statements then also carry ``parameter_spread`` (one sigma of the mean's prediction from
        the plant's stated uncertainty, the statement's unit) and ``z_with_uncertainty`` (the
        largest ``mean / sqrt(se^2 + spread^2)`` of the run).

    Returns
    -------
    list of dict
        ``observable`` (``weave_real``, ``weave_imag``, ``lean_rate_gain``, ``fork_angle_gain``,
        ``gain_ratio``, ``lean_rate_phase``, ``fork_angle_phase``, ``*_on_minus_off``),
        ``controller``, ``where`` (range and unit), ``size`` (mean observed - predicted, rad/s, dB
        or deg) and ``z``; with ``spread`` also ``parameter_spread`` and ``z_with_uncertainty``.
    """
    base = _series(obs, pred)
    shifted = [_series(obs, p) for p in spread]
    statements: list[dict[str, Any]] = []
    for key, (x, mean, n, s) in base.items():
        ctl, name = key
        unit = "m/s" if name.startswith("weave") else "Hz"
        se = s / np.sqrt(n)
        spread_sd = None
        if shifted:
            d2 = np.zeros_like(mean)
            for other in shifted:
                if key in other and other[key][1].shape == mean.shape:
                    d = other[key][1] - mean
                    if name.endswith("_phase") or name.endswith("_phase_on_minus_off"):
                        d = (d + 180.0) % 360.0 - 180.0
                    d2 += d**2
            spread_sd = np.sqrt(d2)
        statements += _runs(x, x, mean, mean / se, name, ctl, unit, threshold, se, spread_sd)
    return sorted(statements, key=lambda s: -abs(s["z"]))
