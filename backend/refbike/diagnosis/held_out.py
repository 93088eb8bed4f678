"""The winner checked on conditions it was not fitted to, beside the nominal model.

Three checks (:func:`held_out`): refit without the Bode trials and predict them (``held_out`` =
"bode trials"; a parameter that only the Bode trials determine, such as an encoder scale, is then
free and this check says little about it), refit without each impulse speed in turn and predict
that speed's weave (``each_speed``), and refit without each band of Bode frequencies in turn and
predict that band's gains (``each_frequency_band``). The refits are independent tasks of a
:class:`~refbike.diagnosis.search.FitRunner`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .fitting import FitResult, Hypothesis, fit_hypothesis
from .observations import Observations
from .predict import Prediction, Setting, error_measures, estimator_bias, predict
from .search import FitRunner

__all__ = ["held_out", "frequency_bands", "N_FREQUENCY_BANDS"]

#: Bode frequency bands held out in turn (at most this many; each with at least two windows)
N_FREQUENCY_BANDS = 4


def frequency_bands(obs: Observations) -> list[list[int]]:
    """Bode observations split into contiguous frequency bands of about equal count (both
    controllers together, so a band's trials are predicted from the other frequencies)."""
    order = sorted(range(len(obs.bode)), key=lambda i: obs.bode[i].frequency_hz)
    k = min(N_FREQUENCY_BANDS, len(order) // 2)
    return [list(map(int, part)) for part in np.array_split(order, k)] if k >= 2 else []


def _refit_task(setting: Setting, obs: Observations, hyp: Hypothesis, weave: Sequence[int] | None,
                bode: Sequence[int] | None, bias: NDArray[np.complex128], use_speed: bool, start: NDArray[np.float64],
                full_bias: NDArray[np.complex128] | None) -> tuple[FitResult, Prediction]:
    """Refit on the observations kept (``weave``, ``bode``: indices; None keeps all) and predict
    every observation with ``full_bias`` (None: the refitted model's own estimator bias)."""
    train = dataclasses.replace(obs, weave=obs.weave if weave is None else tuple(obs.weave[i] for i in weave),
                                bode=obs.bode if bode is None else tuple(obs.bode[i] for i in bode))
    refit = fit_hypothesis(setting, train, hyp, bias=bias, use_speed=use_speed, start=start)
    model = refit.hypothesis.model(refit.x)
    return refit, predict(setting, model, obs, estimator_bias(setting, model, obs) if full_bias is None else full_bias)


def _bode_task(obs: Observations, fit: FitResult, full_bias: NDArray[np.complex128], use_speed: bool) -> tuple[Any, ...]:
    return (fit.hypothesis, None, [], full_bias[:len(obs.weave)], use_speed, fit.x, None)


def _speed_tasks(obs: Observations, fit: FitResult, full_bias: NDArray[np.complex128], use_speed: bool) -> list[tuple[Any, ...]]:
    nw = len(obs.weave)
    tasks = []
    for v in sorted({o.speed for o in obs.weave}):
        keep = [i for i, o in enumerate(obs.weave) if o.speed != v]
        bias = np.concatenate([full_bias[keep], full_bias[nw:]])
        tasks.append((fit.hypothesis, keep, None, bias, use_speed, fit.x, full_bias))
    return tasks


def _band_tasks(obs: Observations, fit: FitResult, full_bias: NDArray[np.complex128], bands: list[list[int]],
                use_speed: bool) -> list[tuple[Any, ...]]:
    nw, nb = len(obs.weave), len(obs.bode)
    tasks = []
    for band in bands:
        keep = [i for i in range(nb) if i not in band]
        bias = np.concatenate([full_bias[:nw], full_bias[nw:nw + nb][keep], full_bias[nw + nb:][keep]])
        tasks.append((fit.hypothesis, None, keep, bias, use_speed, fit.x, full_bias))
    return tasks


def _bode_check(obs: Observations, nominal: FitResult, refit: FitResult, pred: Prediction) -> dict[str, Any]:
    held = {key: v for key, v in error_measures(obs, pred).items() if key.startswith("bode")}
    nominal_held = {key: v for key, v in nominal.errors.items() if key.startswith("bode")}
    return {"held_out": "bode trials", "refit_parameters": refit.effects(), "error_held_out": held,
            "error_nominal": nominal_held, "improves": bool(all(held[key] < nominal_held[key] for key in held))}


def _speed_check(obs: Observations, nominal: FitResult, preds: Sequence[Prediction]) -> dict[str, Any]:
    speeds = sorted({o.speed for o in obs.weave})
    held_err: list[float] = []
    nominal_err: list[float] = []
    for v, pred in zip(speeds, preds):
        for i in (i for i, o in enumerate(obs.weave) if o.speed == v):
            o = obs.weave[i]
            held_err += [abs(o.sigma - pred.sigma[i]), abs(o.omega - pred.omega[i])]
            nominal_err += [abs(o.sigma - nominal.prediction.sigma[i]), abs(o.omega - nominal.prediction.omega[i])]
    return {"held_out": "each impulse speed in turn", "speeds": speeds,
            "weave_error_held_out": float(np.mean(held_err)), "weave_error_nominal": float(np.mean(nominal_err)),
            "improves": bool(np.mean(held_err) < np.mean(nominal_err))}


def _band_check(obs: Observations, nominal: FitResult, bands: list[list[int]], preds: Sequence[Prediction]) -> dict[str, Any]:
    held_err: list[float] = []
    nominal_err: list[float] = []
    for band, pred in zip(bands, preds):
        for i in band:
            o = obs.bode[i]
            held_err += [abs(o.lean_rate_db - pred.lean_rate_db[i]), abs(o.fork_angle_db - pred.fork_angle_db[i])]
            nominal_err += [abs(o.lean_rate_db - nominal.prediction.lean_rate_db[i]),
                            abs(o.fork_angle_db - nominal.prediction.fork_angle_db[i])]
    edges = [[float(min(obs.bode[i].frequency_hz for i in b)), float(max(obs.bode[i].frequency_hz for i in b))] for b in bands]
    return {"held_out": "each band of Bode frequencies in turn", "bands_hz": edges,
            "bode_error_held_out_db": float(np.mean(held_err)), "bode_error_nominal_db": float(np.mean(nominal_err)),
            "improves": bool(np.mean(held_err) < np.mean(nominal_err))}


def held_out(runner: FitRunner, setting: Setting, obs: Observations, fit: FitResult, nominal: FitResult,
             use_speed: bool) -> dict[str, Any]:
    """The three held-out checks of ``fit`` (see the module docstring), each beside ``nominal``.

    Returns
    -------
    dict
        ``held_out``, ``refit_parameters``, ``error_held_out``, ``error_nominal``, ``improves``
        (Bode trials held out), ``each_speed`` and ``each_frequency_band``, each where the
        observations allow it ({} for a model without parameters).
    """
    if not fit.hypothesis.n_parameters or not (obs.weave or obs.bode):
        return {}
    full_bias = estimator_bias(setting, fit.hypothesis.model(fit.x), obs)
    bands = frequency_bands(obs)
    with_bode = bool(obs.bode and obs.weave)
    with_speeds = len({o.speed for o in obs.weave}) >= 3
    tasks = ([_bode_task(obs, fit, full_bias, use_speed)] if with_bode else []) \
        + (_speed_tasks(obs, fit, full_bias, use_speed) if with_speeds else []) \
        + (_band_tasks(obs, fit, full_bias, bands, use_speed) if len(bands) >= 2 else [])
    done = runner.map(_refit_task, tasks, ["checking the winner on held-out trials"] * len(tasks), (0.95, 0.95))
    out: dict[str, Any] = {}
    if with_bode:
        refit, pred = done.pop(0)
        out.update(_bode_check(obs, nominal, refit, pred))
    if with_speeds:
        n = len({o.speed for o in obs.weave})
        out["each_speed"] = _speed_check(obs, nominal, [p for _, p in done[:n]])
        done = done[n:]
    if len(bands) >= 2:
        out["each_frequency_band"] = _band_check(obs, nominal, bands, [p for _, p in done])
    return out
