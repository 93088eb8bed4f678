"""The blind suite: experiments with one concealed effect, diagnosed without being told.

:func:`blind_case` draws an effect of :data:`BLIND_CASES` with a detectable magnitude (uniform in
the effect class's ``BLIND`` range, which excludes the neutral value, so an "effect" of k = 0.99
is not asked for), simulates
an experiment with it (:func:`refbike.diagnosis.synthetic.generate_experiment`), diagnoses it and
scores the result: whether the top-ranked model names the effect and how far its magnitude is.

The uncertainty tier (``uncertainty_scale > 0``, issue 19) first draws the bicycle itself within
its stated uncertainty (:func:`draw_bicycle`: every uncertain parameter uniform within
``uncertainty_scale`` x its stated ``[-minus, +plus]``) and conceals that, with the effect on top:
the lab still believes the nominal values. With no effect the diagnosis must then answer
``within_parameter_uncertainty`` or ``no_significant_mismatch`` and never name an effect; with
one it must still name and size it.
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from refbike.dynamics.feasibility import check_feasibility
from refbike.dynamics.parameters import ParameterSet
from refbike.trials.analysis import analyse_experiment
from refbike.trials.manifest import load_experiment

from .effects import EFFECT_TYPES, Effect, ParameterErrorEffect, make_effect
from .prior import IMPLAUSIBLE_SIGMAS, sigmas_from_stated, stated_sigma, uncertain_parameters
from .report import diagnose
from .synthetic import generate_experiment

__all__ = ["BLIND_CASES", "BlindResult", "blind_case", "draw_effect", "draw_bicycle", "QUIET_VERDICTS",
           "MAX_DRAWS"]

#: the verdicts that name no effect
QUIET_VERDICTS = ("no_significant_mismatch", "within_parameter_uncertainty")
#: bicycles drawn before a blind case gives up on finding one the trials can be recorded on (the
#: thesis bicycle's stated ranges hold about 1 feasible bicycle in 6: its front assembly's inertia
#: tensor often stops being positive definite within them)
MAX_DRAWS = 200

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
    #: the concealed deviations of the bicycle itself (uncertainty tier; SI units), else {}
    drawn: dict[str, float] = field(default_factory=dict)
    #: a concealed parameter error within its stated uncertainty (then the quiet verdict
    #: ``within_parameter_uncertainty`` is a right answer, with the error named and sized)
    truth_within_uncertainty: bool = False

    @property
    def passed(self) -> bool:
        """No effect: a verdict that names none. One effect: named and sized within 15 % with a
        verdict that says there is something to explain (``explained`` or ``ambiguous``; or
        ``within_parameter_uncertainty`` when the effect is a parameter error within its stated
        uncertainty)."""
        if self.truth == "none":
            return self.verdict in QUIET_VERDICTS
        allowed = {"explained", "ambiguous"} | ({"within_parameter_uncertainty"} if self.truth_within_uncertainty else set())
        return self.named and self.magnitude_error <= 0.15 and self.verdict in allowed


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


def draw_bicycle(rng: np.random.Generator, nominal: ParameterSet, scale: float = 1.0,
                 exclude: tuple[str, ...] = ()) -> list[Effect]:
    """A bicycle within its stated uncertainty, as parameter errors on ``nominal``.

    Every parameter of the linear model with a stated uncertainty (but ``exclude``) is drawn
    uniformly within ``scale`` x its stated ``[-minus, +plus]``; a draw that is not a physically
    feasible bicycle is drawn again (at most :data:`MAX_DRAWS` times).

    Raises
    ------
    ValueError
        When no feasible bicycle was drawn.
    """
    names = [n for n in uncertain_parameters(nominal) if n not in exclude]
    for _ in range(MAX_DRAWS):
        values = {}
        for n in names:
            minus, plus = stated_sigma(nominal, n)  # type: ignore[misc]
            lo, hi = ParameterErrorEffect.bounds_for(nominal, n)
            u = float(rng.uniform(-1.0, 1.0)) * scale
            values[n] = float(np.clip(nominal[n] + (u * plus if u > 0 else u * minus), lo, hi))
        if check_feasibility(nominal.with_values(values)).feasible:
            return [ParameterErrorEffect(parameter=n, value=v) for n, v in values.items()]
    raise ValueError(f"no feasible bicycle within {scale:g} x the stated uncertainty of {nominal.name!r} in {MAX_DRAWS} draws")


def blind_case(name: str, seed: int, nominal: ParameterSet, folder: str | Path | None = None, *,
               uncertainty_scale: float = 0.0, parameters: Sequence[str] | None = None,
               generate: Mapping[str, Any] | None = None) -> BlindResult:
    """Simulate, diagnose and score one blind case.

    Parameters
    ----------
    name : str
        A key of :data:`BLIND_CASES`.
    seed : int
    nominal : ParameterSet
        The plant as the lab believes it is.
    folder : path, optional
        Where the experiment is written (default: a temporary folder).
    uncertainty_scale : float
        0: the bicycle is the nominal one. Otherwise the uncertainty tier: the bicycle is drawn
        within this share of its stated uncertainty (:func:`draw_bicycle`) and the effect put on top.
    parameters : sequence of str, optional
        The parameter errors the diagnosis offers (default: all).
    generate : mapping, optional
        Keyword arguments for :func:`~refbike.diagnosis.synthetic.generate_experiment` (e.g.
        fewer ``impulse_speeds`` for a quick case).
    """
    rng = np.random.default_rng(seed)
    effects = draw_effect(name, rng, nominal)
    truth_params = effects[0].parameters if effects else {}
    drawn: list[Effect] = []
    with tempfile.TemporaryDirectory() as tmp:
        for attempt in range(MAX_DRAWS):
            if uncertainty_scale > 0:
                drawn = draw_bicycle(rng, nominal, uncertainty_scale, exclude=tuple(truth_params) if name == "parameter_error" else ())
            try:
                gen = generate_experiment(folder or tmp, nominal, drawn + effects, seed=seed, **dict(generate or {}))
                experiment = load_experiment(gen.manifest)
                analysis = analyse_experiment(experiment)  # a recording beyond the sensors' range is refused here
                break
            except ValueError:
                # the loop diverges (or grows beyond what the sensors record): on the nominal
                # bicycle that is the effect's doing; a drawn bicycle is drawn again
                if not drawn or attempt == MAX_DRAWS - 1:
                    raise
        report = diagnose(experiment, analysis, parameters=parameters)
    top = report["ranking"][0]["effects"] if report["ranking"] else []
    match = next((e for e in top if e["effect"] == name and (name != "parameter_error" or set(e["parameters"]) == set(truth_params))), None)
    error = _relative_error(truth_params, match["parameters"], name, nominal) if match else float("inf")
    within = False
    if name == "parameter_error":
        (key, value), = truth_params.items()
        z = sigmas_from_stated(nominal, key, value)
        within = z is not None and abs(z) <= IMPLAUSIBLE_SIGMAS
    return BlindResult(name, truth_params, report["verdict"], top, match is not None, error if effects else 0.0,
                       {e.parameter: e.value for e in drawn if isinstance(e, ParameterErrorEffect)}, within)
