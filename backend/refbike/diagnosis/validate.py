"""Validation of a diagnosed model on recordings it was not fitted to (``refbike validate``).

The model of a diagnosis report (its best ranking entry) predicts every observation of another
experiment like for like (the same sampled loop and the same estimators as the diagnosis), and
the contract's ``fit`` block is computed for the nominal model and for that model.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from refbike.trials.analysis import ExperimentAnalysis
from refbike.trials.manifest import Experiment

from .compensate import diagnosed_model
from .observations import collect_observations
from .predict import Model, error_measures, estimator_bias, predict
from .report import setting_from_experiment

__all__ = ["validate"]


def validate(experiment: Experiment, report: Mapping[str, Any], analysis: ExperimentAnalysis | None = None) -> dict[str, Any]:
    """The fit block (``nominal``, ``best``) of ``report``'s model on ``experiment``'s recordings.

    Returns
    -------
    dict
        ``fit`` {``nominal``, ``best``} (mean absolute weave error rad/s, Bode error dB, per
        controller), ``model`` (the effects used), ``observations`` (counts), ``improves``
        (every measure of the model below the nominal one).
    """
    obs = collect_observations(experiment, analysis)
    if not obs.weave and not obs.bode:
        raise ValueError(f"{experiment.path.name}: no usable weave or Bode observation in the trials")
    setting = setting_from_experiment(experiment)
    dm = diagnosed_model(report)
    out: dict[str, Any] = {}
    for name, model in (("nominal", Model()), ("best", dm.model())):
        bias = estimator_bias(setting, model, obs)
        out[name] = error_measures(obs, predict(setting, model, obs, bias))
    improves = all(out["best"][k] < out["nominal"][k] for k in out["best"] if k in out["nominal"])
    return {"fit": out, "model": [e.as_dict() for e in dm.effects], "observations": {"weave": len(obs.weave), "bode": len(obs.bode)},
            "improves": bool(improves)}
