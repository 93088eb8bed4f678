"""The sensitivity study as one call a background job can make.

:func:`run_sensitivity_job` takes the plant's parameter document (the contract's JSON, with
uncertainties), the study options, a progress callback and a cancel check, runs the
one-at-a-time and the Sobol study in batches on a Dask cluster (the configured scheduler, else a
local cluster of processes) and returns a JSON-able dict for the pages.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from refbike.dynamics.controllers import THESIS_SIL, SilController
from refbike.dynamics.errors import ParameterError
from refbike.dynamics.parameters import parameter_set_from_dict
from refbike.sensitivity.metrics import (
    DEFAULT_BODE_SPEED,
    DEFAULT_FREQUENCIES_HZ,
    DEFAULT_SPEEDS,
    METRICS,
    evaluate,
    problem_from_values,
)
from refbike.sensitivity.oat import oat_design, oat_result, ranking
from refbike.sensitivity.precision import precision_table, within_tolerance
from refbike.sensitivity.runner import SCHEDULER_ENV, Cancelled, Progress, StudyCancelled, evaluate_in_batches, shared_client
from refbike.sensitivity.sobol import base_rows, salib_problem, sobol_indices_on, sobol_samples

__all__ = ["DEFAULT_OPTIONS", "SensitivityOptionError", "run_sensitivity_job", "sobol_study"]

#: the thesis's design (Chapter 3): trail 0.0803 -> 0.0763 m, five dependent parameters, the
#: reference re-solved at every speed as the firmware did, SIL 6.5 m/s / 2 / 0.7
DEFAULT_OPTIONS: dict[str, Any] = {
    "changed": {"c": 0.0763},
    "dependent": ["IRyy", "IBxx", "IBxz", "IFyy", "zB"],
    "solve_at": "each_speed",
    "sil": dataclasses.asdict(THESIS_SIL),
    "speeds": DEFAULT_SPEEDS.tolist(),
    "bode_speed": DEFAULT_BODE_SPEED,
    "frequencies_hz": DEFAULT_FREQUENCIES_HZ.tolist(),
    "names": None,
    "studies": ["oat", "sobol"],
    "oat_points": 21,
    "sobol_n": 512,
    "num_resamples": 200,
    "conf_level": 0.95,
    "seed": 0,
    "tolerance": {"eigenvalue_error": 0.2, "bode_error": 1.0},
    "batch_size": 2000,
    #: what the study is of, echoed in ``setup`` for the pages (e.g. ``{"id", "version", "name"}`` of a design)
    "design": None,
}


class SensitivityOptionError(ValueError):
    """A bad option or parameter document; ``field`` names it (the job runner reads it)."""

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


def _options(options: Mapping[str, Any] | None) -> dict[str, Any]:
    opts = dict(DEFAULT_OPTIONS)
    unknown = sorted(set(options or {}) - set(opts))
    if unknown:
        raise SensitivityOptionError(f"unknown option {unknown[0]!r} (known: {', '.join(opts)})", unknown[0])
    opts.update(options or {})
    studies = list(opts["studies"])
    if not studies or set(studies) - {"oat", "sobol"}:
        raise SensitivityOptionError("studies: a non-empty list of 'oat' and 'sobol'", "studies")
    for key in ("oat_points", "sobol_n", "num_resamples", "batch_size"):
        if not isinstance(opts[key], int) or isinstance(opts[key], bool) or opts[key] < 1:
            raise SensitivityOptionError(f"{key}: must be a positive integer, got {opts[key]!r}", key)
    if not 0 < float(opts["conf_level"]) < 1:
        raise SensitivityOptionError("conf_level: must be in (0, 1)", "conf_level")
    return opts


def sobol_study(
    client: Any,
    fn: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    salib: dict[str, Any],
    X: NDArray[np.float64],
    n_base: int,
    num_resamples: int,
    conf_level: float,
    seed: int | None,
    tolerance: Mapping[str, float],
    batch_size: int,
    progress: Progress | None = None,
    cancelled: Cancelled | None = None,
    span: tuple[float, float] = (0.0, 0.95),
    timing: dict[str, float] | None = None,
) -> dict[str, Any]:
    """The cluster part of the Sobol study: the samples in batches, then SALib's estimators.

    The job and ``bench/bench_sobol.py`` both call this, so the benchmark times the job's code.

    Parameters
    ----------
    client : distributed.Client
    fn : callable
        Scores a block of rows, ``(k, d) -> (k, len(METRICS))``.
    salib : dict
        The SALib problem ``X`` was drawn from.
    X : ndarray, shape (n_base * (d + 2), d)
        :func:`~refbike.sensitivity.sobol.sobol_samples`.
    n_base, num_resamples, conf_level, seed
        As the options of :func:`run_sensitivity_job`.
    tolerance : mapping
        Per metric, for the distribution over the base rows.
    batch_size : int
        Rows per task at most.
    progress, cancelled, span
        As :func:`~refbike.sensitivity.runner.evaluate_in_batches`; ``progress`` reaches ``span[1]``
        once the samples are scored.
    timing : dict, optional
        Gets ``sobol_samples`` and ``sobol_indices`` (s).

    Returns
    -------
    dict
        JSON-able: ``n_base``, ``n_samples``, ``seed``, one entry per metric, ``distribution``.
    """
    metric_names = tuple(m for m, _ in METRICS)
    timing = {} if timing is None else timing
    progress = progress or (lambda fraction, message: None)
    t0 = time.perf_counter()
    Y = evaluate_in_batches(fn, X, client, batch_size, progress, cancelled, span, "Sobol samples")
    timing["sobol_samples"] = time.perf_counter() - t0
    progress(span[1], "Sobol indices (bootstrap)")
    if cancelled is not None and cancelled():
        raise StudyCancelled()
    t0 = time.perf_counter()
    sob: dict[str, Any] = {"n_base": n_base, "n_samples": int(X.shape[0]), "seed": seed}
    # one task per metric: the two bootstraps run side by side on the workers
    sob.update(zip(metric_names, sobol_indices_on(client, salib, Y, num_resamples, conf_level, seed)))
    sob["distribution"] = within_tolerance(Y[base_rows(X.shape[0], salib["num_vars"])], tolerance, metric_names)
    timing["sobol_indices"] = time.perf_counter() - t0
    return sob


def run_sensitivity_job(
    params_doc: Mapping[str, Any],
    options: Mapping[str, Any] | None,
    progress: Progress,
    cancelled: Cancelled,
    *,
    scheduler: str | None = None,
    n_workers: int = 2,
) -> dict[str, Any]:
    """Run the one-at-a-time and Sobol studies of a model-matching design.

    Parameters
    ----------
    params_doc : mapping
        The nominal (measured) plant as the contract's parameter-set JSON, with ``uncertainty``.
    options : mapping, optional
        Overrides of :data:`DEFAULT_OPTIONS` (speeds m/s, frequencies Hz, tolerances 1/s and dB).
    progress : callable
        ``progress(fraction, message)``; may raise to abort.
    cancelled : callable
        Returns True to stop; the runner then raises
        :class:`~refbike.sensitivity.runner.StudyCancelled`.
    scheduler : str, optional
        The Dask scheduler to run on (the operator's setting, never a request's); default
        ``$REFBIKE_DASK_SCHEDULER``, else a local cluster.
    n_workers : int
        Worker processes of a local cluster.

    Returns
    -------
    dict
        JSON-able: ``setup``, ``oat``, ``sobol``, ``precision``, ``cluster``, ``timing_s``.

    Raises
    ------
    SensitivityOptionError
        For a bad option or parameter document (``field`` names it).
    StudyCancelled
        When ``cancelled()`` returned True.
    """
    t_start = time.perf_counter()
    opts = _options(options)
    try:
        plant = parameter_set_from_dict(params_doc)
        sil = SilController(**opts["sil"])
        names = opts["names"] or [n for n, (m, p) in plant.uncertainty.items() if m + p > 0 and n != "g"]
        problem = problem_from_values(
            plant, opts["changed"], opts["dependent"], opts["solve_at"], sil, names,
            speeds=opts["speeds"], bode_speed=float(opts["bode_speed"]), frequencies_hz=opts["frequencies_hz"],
        )
        design = oat_design(plant, names, opts["oat_points"]) if "oat" in opts["studies"] else None
        salib = salib_problem(plant, names) if "sobol" in opts["studies"] else None
        X_sobol = sobol_samples(salib, opts["sobol_n"], opts["seed"]) if salib else None
    except ParameterError as exc:
        raise SensitivityOptionError(str(exc), getattr(exc, "field", None)) from None
    except (TypeError, ValueError) as exc:
        raise SensitivityOptionError(str(exc)) from None
    progress(0.0, "design solved; starting the cluster")
    n_oat = 0 if design is None else design.X.shape[0]
    n_sobol = 0 if X_sobol is None else X_sobol.shape[0]
    split = 0.95 * n_oat / (n_oat + n_sobol)
    fn = functools.partial(evaluate, problem)
    metric_names = tuple(m for m, _ in METRICS)
    result: dict[str, Any] = {
        "setup": {
            "plant": plant.name,
            "changed": dict(opts["changed"]),
            "dependent": list(opts["dependent"]),
            "solve_at": opts["solve_at"],
            "sil": dict(opts["sil"]),
            "names": list(names),
            "speeds": problem.speeds.tolist(),
            "bode_speed": problem.bode_speed,
            "frequencies_hz": problem.frequencies_hz.tolist(),
            "metrics": {m: u for m, u in METRICS},
            "design": opts["design"],
        },
        "oat": None,
        "sobol": None,
        "precision": None,
    }
    timing: dict[str, float] = {}
    with shared_client(scheduler, n_workers) as client:
        timing["cluster_start"] = time.perf_counter() - t_start
        info = client.scheduler_info()
        result["cluster"] = {
            "scheduler": client.scheduler.address,
            "local": not (scheduler or os.environ.get(SCHEDULER_ENV)),
            "workers": len(info.get("workers", {})),
        }
        if design is not None:
            t0 = time.perf_counter()
            Y = evaluate_in_batches(fn, design.X, client, opts["batch_size"], progress, cancelled, (0.0, split), "one-at-a-time")
            oat = oat_result(design, Y)
            result["oat"] = oat.to_dict()
            result["oat"]["ranking_by"] = {
                by: {m: ranking(oat, m, by) for m in metric_names} for by in ("max_error", "error_20pct", "slope")
            }
            result["precision"] = precision_table(oat, opts["tolerance"])
            timing["oat"] = time.perf_counter() - t0
        if X_sobol is not None:
            result["sobol"] = sobol_study(
                client, fn, salib, X_sobol, opts["sobol_n"], opts["num_resamples"], float(opts["conf_level"]),
                opts["seed"], opts["tolerance"], opts["batch_size"], progress, cancelled, (split, 0.95), timing,
            )
    timing["total"] = time.perf_counter() - t_start
    result["timing_s"] = timing
    progress(1.0, "done")
    return result

