"""The blind suite: experiments with one concealed effect, diagnosed without being told.

:func:`blind_case` draws an effect of :data:`BLIND_CASES` with a detectable magnitude (uniform in
the effect class's ``BLIND`` range, which excludes the neutral value, so an "effect" of k = 0.99
is not asked for), simulates
an experiment with it (:func:`refbike.diagnosis.synthetic.generate_experiment`), diagnoses it and
scores the result: whether the top-ranked model names the effect and how far its magnitude is.
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from refbike.dynamics.parameters import ParameterSet
from refbike.trials.manifest import load_experiment

from .effects import EFFECT_TYPES, Effect, make_effect
from .report import diagnose
from .synthetic import generate_experiment

__all__ = ["BLIND_CASES", "BlindResult", "blind_case", "draw_effect"]

#: per effect: parameter -> detectable range drawn from (contract units; parameter errors: factors on
#: the nominal value); "none" conceals nothing
BLIND_CASES: Mapping[str, Mapping[str, tuple[float, float]]] = {
    "none": {}, **{name: cls.BLIND for name, cls in EFFECT_TYPES.items()}}


def draw_effect(name: str, rng: np.random.Generator, nominal: ParameterSet) -> list[Effect]:
    """One effect of kind ``name`` with a detectable random magnitude ([] for ``"none"``)."""
    ranges = BLIND_CASES[name]
    if name == "none":
        return []
    if name == "parameter_error":
        param = str(rng.choice(sorted(ranges)))
        factor = float(rng.uniform(*ranges[param]))
        return [make_effect(name, {param: nominal[param] * factor})]
    return [make_effect(name, {k: float(rng.uniform(*r)) for k, r in ranges.items()})]


@dataclass(frozen=True)
class BlindResult:
    """How one blind case went."""

    truth: str
    truth_parameters: dict[str, float]
    verdict: str
    top_effects: list[dict[str, Any]]
    named: bool
    magnitude_error: float

    @property
    def passed(self) -> bool:
        if self.truth == "none":
            return self.verdict == "no_significant_mismatch"
        return self.named and self.magnitude_error <= 0.15 and self.verdict != "no_significant_mismatch"


def _relative_error(truth: Mapping[str, float], found: Mapping[str, float], name: str,
                    nominal: ParameterSet | None = None) -> float:
    """Largest relative error of the effect's size (its distance from neutral) over its parameters.

    For a parameter error the size is the deviation from the nominal value, so finding IBzz = 2.6
    when the truth is 2.65 and the lab believed 1.94 is a 7 % error, not 2 %.
    """
    neutral = EFFECT_TYPES[name].NEUTRAL
    errs = []
    for key, value in truth.items():
        if key not in found:
            return float("inf")
        if name == "speed_sensor_calibration":
            # compare the speed error the calibration causes over the trials' range (1.5-5 m/s)
            v = np.linspace(1.5, 5.0, 8)
            t = truth["slope"] * v + truth["offset"] - v
            f = found["slope"] * v + found["offset"] - v
            return float(np.max(np.abs(f - t)) / np.max(np.abs(t)))
        base = neutral.get(key, 0.0) if name != "parameter_error" else (nominal[key] if nominal is not None else 0.0)
        errs.append(abs(found[key] - value) / abs(value - base))
    return float(max(errs)) if errs else 0.0


def blind_case(name: str, seed: int, nominal: ParameterSet, folder: str | Path | None = None) -> BlindResult:
    """Simulate, diagnose and score one blind case."""
    rng = np.random.default_rng(seed)
    effects = draw_effect(name, rng, nominal)
    with tempfile.TemporaryDirectory() as tmp:
        gen = generate_experiment(folder or tmp, nominal, effects, seed=seed)
        report = diagnose(load_experiment(gen.manifest))
    top = report["ranking"][0]["effects"] if report["ranking"] else []
    truth_params = effects[0].parameters if effects else {}
    match = next((e for e in top if e["effect"] == name and (name != "parameter_error" or set(e["parameters"]) == set(truth_params))), None)
    error = _relative_error(truth_params, match["parameters"], name, nominal) if match else float("inf")
    return BlindResult(name, truth_params, report["verdict"], top, match is not None, error if effects else 0.0)
