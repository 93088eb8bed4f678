"""The plant's stated parameter uncertainty in the null hypothesis.

The nominal model's predictions are uncertain because its parameters are: a parameter set
states, per parameter, a one-sigma uncertainty (:mod:`refbike.diagnosis.prior`). This module
propagates that uncertainty through the same like-for-like prediction chain the fits use
(sampled loop, weave estimator bias, Bode window bias: :func:`refbike.diagnosis.predict.predict`)
and asks whether the recordings differ from the nominal model by more than it allows.

Propagation is linear: :func:`parameter_spread` differences the standardised residuals
centrally over +-half a stated sigma of each uncertain parameter (two predictions per
parameter, a few milliseconds each; the estimator bias of the nominal model is kept, since it
changes slowly with the parameters), giving the Jacobian ``J`` (n observations x m parameters,
per one sigma). Linearisation rather than an ensemble: the spread is wanted per observation and
per parameter (which parameter's re-measurement would shrink it most), which an ensemble only
gives with many more predictions, and the nonlinear part is taken care of where it matters by
refitting (:func:`uncertainty_null` fits the parameters themselves, MAP, through the full chain).

- :func:`uncertainty_null`: the null hypothesis "nominal within its stated uncertainty": every
  uncertain parameter fitted at once with its Gaussian prior. Its criterion is ``chi2 + prior``
  (the best the stated uncertainty allows, profiled): the parameters are not free parameters a
  finding proposes but nuisances with a known spread, so they pay no ``k ln n``; a hypothesis
  must beat this by the search's strong-evidence margin, its own free parameters paying
  ``k ln n`` in its BIC, before it counts as a finding. (The Laplace evidence would add
  ``ln det(I + J'J)``, reported as ``occam``: with it, one parameter error at 2 sigma beat the
  whole stated spread on bicycles drawn within it, a false "re-measure" alarm.)
- :func:`component_checks`: per component of a model, whether what it does to the predictions
  lies within the spread (``s' (I + J J')^-1 s`` below :data:`WITHIN_CRITERION`, ``s`` the
  component's signature) or, for a parameter error, whether its value is within
  :data:`~refbike.diagnosis.prior.IMPLAUSIBLE_SIGMAS` of the stated one.
- :func:`spread_shares`: each parameter's share of the predicted spread, so the report can say
  whose re-measurement would shrink it most.

Numerics only: no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from refbike.dynamics.parameters import UNITS, ParameterSet

from .effects import EFFECT_TYPES, ParameterErrorEffect
from .fitting import Component, FitResult, Hypothesis, fit_hypothesis, prior_rows, prior_terms, residuals, robust_chi2
from .observations import Observations
from .predict import Prediction, Setting, estimator_bias, predict
from .prior import IMPLAUSIBLE_SIGMAS, sigmas_from_stated, stated_sigma, symmetric_sigma, uncertain_parameters

__all__ = ["ParameterSpread", "UncertaintyNull", "parameter_spread", "uncertainty_null", "null_start", "null_fit", "component_checks",
           "spread_shares", "null_sentence", "describe_value", "WITHIN_CRITERION", "NULL_MAX_NFEV", "effect_components",
           "joint_fit", "joint_effects", "joint_criterion", "joint_margin", "noise_scale", "parameters_matter", "N_JOINT", "JOINT_BIC_WINDOW", "NOISE_FLOOR"]

#: a component whose signature leaves less than this (chi-square units) beyond the parameter
#: spread could be the plant's parameters within their stated uncertainty (the search's
#: strong-evidence threshold)
WITHIN_CRITERION = 10.0
#: function evaluations of the null's joint MAP fit (it starts from the linear solution)
NULL_MAX_NFEV = 20
#: central-difference half step, stated sigmas
HALF_STEP = 0.5
#: candidate effect sets refitted with the uncertain parameters beside them (:func:`joint_fit`)
N_JOINT = 3
#: ... among the search's fits within this much BIC of its best fit with an effect
JOINT_BIC_WINDOW = 30.0
#: like-for-like refits of a joint fit (each with the estimator bias of the last)
JOINT_BIAS_ROUNDS = 2
#: function evaluations of each of a joint fit's least-squares runs
JOINT_MAX_NFEV = 20
#: the spread's linear gain on a fit's residuals (tempered chi-square) beyond its effective number
#: of parameters from which the parameters are taken to be off (:func:`parameters_matter`)
PARAMETERS_MATTER = 10.0
#: the floor of :func:`noise_scale` (chi-square per degree of freedom)
NOISE_FLOOR = 0.1


@dataclass(frozen=True, eq=False)
class ParameterSpread:
    """The linearised effect of the plant's stated uncertainty on every prediction.

    Attributes
    ----------
    names : tuple of str
        The uncertain parameters (paper's order).
    sigma : ndarray, shape (m,)
        One symmetric sigma per parameter (mean of the stated minus and plus), its unit.
    J : ndarray, shape (n, m)
        Change of the standardised residuals (observed - predicted) / scatter per one sigma.
    columns : list of Prediction
        The nominal prediction with each parameter moved by one sigma (linearised): what
        :func:`refbike.diagnosis.localise.localise` takes as ``spread``.
    """

    names: tuple[str, ...]
    sigma: NDArray[np.float64]
    J: NDArray[np.float64]
    columns: list[Prediction] = field(default_factory=list)

    def whitened(self, r: NDArray[np.float64]) -> float:
        """``r' (I + J J')^-1 r``: what is left of the residuals ``r`` (standardised) beyond
        the parameter spread (Woodbury: ``r'r - g' (I + J'J)^-1 g``, ``g = J'r``)."""
        g = self.J.T @ r
        return float(r @ r - g @ np.linalg.solve(np.eye(len(self.names)) + self.J.T @ self.J, g))

    def effective_parameters(self) -> float:
        """``sum l / (1 + l)`` over the eigenvalues ``l`` of ``J'J``: how many of the parameters
        the data pin down beyond their prior (what a fit of them all uses of the degrees of freedom)."""
        lam = np.clip(np.linalg.eigvalsh(self.J.T @ self.J), 0.0, None)
        return float(np.sum(lam / (1.0 + lam)))

    def occam(self) -> float:
        """``ln det(I + J'J)``: the null's cost for fitting the parameters under their prior."""
        sign, logdet = np.linalg.slogdet(np.eye(len(self.names)) + self.J.T @ self.J)
        return float(logdet) if sign > 0 else 0.0

    def linear_map(self, r0: NDArray[np.float64]) -> NDArray[np.float64]:
        """Linear MAP step (sigmas) of the parameters from residuals ``r0``: argmin
        ``|r0 + J d|^2 + |d|^2``."""
        return -np.linalg.solve(np.eye(len(self.names)) + self.J.T @ self.J, self.J.T @ r0)


def _moved(pred_a: Prediction, pred_b: Prediction, factor: float, base: Prediction) -> Prediction:
    """``base + factor (pred_a - pred_b)`` field by field (phases wrapped)."""
    def lin(a: NDArray[np.float64], b: NDArray[np.float64], c: NDArray[np.float64], wrap: bool = False) -> NDArray[np.float64]:
        if c.size == 0 or a.shape != c.shape:
            return c
        d = a - b
        if wrap:
            d = (d + 180.0) % 360.0 - 180.0
        return c + factor * d

    return Prediction(lin(pred_a.sigma, pred_b.sigma, base.sigma), lin(pred_a.omega, pred_b.omega, base.omega),
                      lin(pred_a.lean_rate_db, pred_b.lean_rate_db, base.lean_rate_db),
                      lin(pred_a.fork_angle_db, pred_b.fork_angle_db, base.fork_angle_db),
                      lin(pred_a.speed_logged, pred_b.speed_logged, base.speed_logged),
                      lin(pred_a.lean_rate_deg, pred_b.lean_rate_deg, base.lean_rate_deg, True),
                      lin(pred_a.fork_angle_deg, pred_b.fork_angle_deg, base.fork_angle_deg, True))


def parameter_spread(setting: Setting, obs: Observations, nominal: FitResult, use_speed: bool,
                     names: Sequence[str] | None = None) -> ParameterSpread | None:
    """The Jacobian of the like-for-like predictions with respect to the uncertain parameters.

    Parameters
    ----------
    setting : Setting
    obs : Observations
    nominal : FitResult
        The nominal model's fit (its ``extra["bias"]``: the estimator bias kept for every step).
    use_speed : bool
        Whether the logged speed is part of the residuals.
    names : sequence of str, optional
        Default: every parameter of the linear model with a stated uncertainty.

    Returns
    -------
    ParameterSpread or None
        None when the plant states no uncertainty (the diagnosis then runs as without this module).
    """
    plant = setting.nominal
    names = uncertain_parameters(plant, names)
    if not names:
        return None
    bias = nominal.extra.get("bias")
    base = nominal.prediction
    cols, preds, sig = [], [], []
    for name in names:
        minus, plus = stated_sigma(plant, name)  # type: ignore[misc]
        lo, hi = ParameterErrorEffect.bounds_for(plant, name)
        v = plant[name]
        up, down = min(v + HALF_STEP * plus, hi), max(v - HALF_STEP * minus, lo)
        if up - down <= 0:
            up, down = v, v
        comp = Component.parameter_error(plant, name)
        hyp = Hypothesis((comp,))
        p_up = predict(setting, hyp.model([up]), obs, bias) if up != v else base
        p_down = predict(setting, hyp.model([down]), obs, bias) if down != v else base
        s = symmetric_sigma(plant, name)
        factor = s / (up - down) if up > down else 0.0
        cols.append(factor * (residuals(obs, p_up, use_speed) - residuals(obs, p_down, use_speed)))
        preds.append(_moved(p_up, p_down, factor, base))
        sig.append(s)
    J = np.column_stack(cols)
    # an observation the model cannot predict (residual pinned at its cap) carries no spread
    J = np.where(np.isfinite(J), J, 0.0)
    return ParameterSpread(tuple(names), np.array(sig), J, preds)


@dataclass(frozen=True, eq=False)
class UncertaintyNull:
    """The nominal model within its stated uncertainty, fitted (every uncertain parameter at once,
    each with its Gaussian prior).

    Attributes
    ----------
    fit : FitResult
        The joint MAP fit (a hypothesis of one parameter error per uncertain parameter).
    criterion : float
        ``chi2 + prior`` of the fit: what a hypothesis's BIC must beat.
    values : dict of str to float
        Fitted values (SI units).
    sigmas : dict of str to float
        Signed sigmas of each fitted value from its stated one.
    contribution : dict of str to float
        Each parameter's share of what the fit explains (``|d_j g_j|`` normalised, ``d_j`` its
        fitted step in sigmas, ``g = -J' r0`` the residuals' pull on it).
    """

    fit: FitResult
    criterion: float
    values: dict[str, float]
    sigmas: dict[str, float]
    contribution: dict[str, float]


def uncertainty_null(setting: Setting, obs: Observations, nominal: FitResult, spread: ParameterSpread,
                     use_speed: bool, starts: Sequence[FitResult] = ()) -> UncertaintyNull:
    """Fit every uncertain parameter at once under its prior (MAP), through the full chain.

    Starts from the best (criterion) of the linear MAP solution and of each fit in ``starts``
    made of parameter errors only (its values, the other parameters at the linear solution), so
    the null is never worse than a parameter-only hypothesis the search met; fits with the
    nominal estimator bias, then refits once with the fitted model's own bias (like for like).
    The two halves, :func:`null_start` (cheap) and :func:`null_fit` (the fits: a task a runner
    can run beside other work), give the same null.
    """
    return null_fit(setting, obs, nominal, spread, use_speed, null_start(setting, obs, nominal, spread, use_speed, starts))


def _map_cost(setting: Setting, obs: Observations, hyp: Hypothesis, bias: NDArray[np.complex128] | None,
              use_speed: bool) -> Callable[[NDArray[np.float64]], float]:
    """``x -> chi2 + prior`` of ``hyp`` at ``x`` (the MAP criterion the fits minimise), with the
    estimator bias ``bias``: what picks a fit's start among candidates."""
    plant = setting.nominal
    terms = prior_terms(plant, hyp)

    def cost(x: NDArray[np.float64]) -> float:
        r = residuals(obs, predict(setting, hyp.model(x), obs, bias), use_speed)
        return robust_chi2(r) + robust_chi2(prior_rows(plant, terms, x))

    return cost


def null_start(setting: Setting, obs: Observations, nominal: FitResult, spread: ParameterSpread, use_speed: bool,
               starts: Sequence[FitResult] = (), costs: dict[bytes, float] | None = None) -> NDArray[np.float64]:
    """The start of :func:`uncertainty_null`'s fit (SI units, one value per ``spread.names``).

    ``costs``: a memo of each candidate's criterion (by its values' bytes), filled here, so the
    start can be found again with more ``starts`` without predicting the same candidates twice.
    """
    plant = setting.nominal
    comps = tuple(Component.parameter_error(plant, n) for n in spread.names)
    hyp = Hypothesis(comps)
    r0 = residuals(obs, nominal.prediction, use_speed)
    d = spread.linear_map(r0)
    lo = np.array([c.lower[0] for c in comps])
    hi = np.array([c.upper[0] for c in comps])
    linear = np.clip(np.array([plant[n] + d[j] * spread.sigma[j] for j, n in enumerate(spread.names)]), lo, hi)
    bias = nominal.extra.get("bias")
    candidates = [linear]
    index = {n: j for j, n in enumerate(spread.names)}
    for f in starts:
        keys = [c.keys[0] for c in f.hypothesis.components]
        if f.hypothesis.components and all(c.effect == "parameter_error" and c.keys[0] in index
                                           for c in f.hypothesis.components):
            x = linear.copy()
            for key, value in zip(keys, f.x):
                x[index[key]] = float(np.clip(value, lo[index[key]], hi[index[key]]))
            candidates.append(x)

    cost = _map_cost(setting, obs, hyp, bias, use_speed)
    memo = {} if costs is None else costs

    def memo_cost(x: NDArray[np.float64]) -> float:
        key = x.tobytes()
        if key not in memo:
            memo[key] = cost(x)
        return memo[key]

    return min(candidates, key=memo_cost) if len(candidates) > 1 else linear


def null_fit(setting: Setting, obs: Observations, nominal: FitResult, spread: ParameterSpread, use_speed: bool,
             x0: NDArray[np.float64], bias: NDArray[np.complex128] | None = None) -> UncertaintyNull:
    """:func:`uncertainty_null` from the start ``x0`` (:func:`null_start`); its first fit with
    the estimator bias ``bias`` (default: the nominal model's; a start from another fit's
    values fits best with that fit's)."""
    plant = setting.nominal
    comps = tuple(Component.parameter_error(plant, n) for n in spread.names)
    hyp = Hypothesis(comps)
    r0 = residuals(obs, nominal.prediction, use_speed)
    bias = nominal.extra.get("bias") if bias is None else bias
    fit = fit_hypothesis(setting, obs, hyp, bias=bias, use_speed=use_speed, start=x0, max_nfev=NULL_MAX_NFEV)
    own = estimator_bias(setting, hyp.model(fit.x), obs)
    refit = fit_hypothesis(setting, obs, hyp, bias=own, use_speed=use_speed, start=fit.x, max_nfev=NULL_MAX_NFEV)
    refit.extra["bias"] = own
    fit = refit if refit.chi2 + refit.prior <= fit.chi2 + fit.prior or not fit.feasible else fit
    criterion = fit.chi2 + fit.prior
    values = {name: float(v) for name, v in zip(spread.names, fit.x)}
    sigmas = {name: float(sigmas_from_stated(plant, name, v) or 0.0) for name, v in values.items()}
    g = -(spread.J.T @ r0)
    fitted = np.array([(values[n] - plant[n]) / spread.sigma[j] for j, n in enumerate(spread.names)])
    parts = np.abs(fitted * g)
    total = float(parts.sum()) or 1.0
    contribution = {name: float(parts[j] / total) for j, name in enumerate(spread.names)}
    return UncertaintyNull(fit, float(criterion), values, sigmas, contribution)


def effect_components(hypothesis: Hypothesis, spread: ParameterSpread) -> tuple[Component, ...]:
    """The components of ``hypothesis`` that are not errors of an uncertain parameter (those the
    joint fit frees anyway, under their priors): the effects a finding proposes."""
    return tuple(c for c in hypothesis.components if not (c.effect == "parameter_error" and c.keys[0] in spread.names))


def joint_effects(fit: FitResult) -> Hypothesis:
    """The effects of a :func:`joint_fit` (its leading components, without the uncertain
    parameters fitted beside them); their values are ``fit.x[:joint_effects(fit).n_parameters]``."""
    return Hypothesis(fit.hypothesis.components[:fit.extra["n_effects"]])


def joint_criterion(fit: FitResult) -> float:
    """``chi2 + prior + k ln n`` of a :func:`joint_fit`, ``k`` its effects' free parameters only: the
    uncertain parameters are nuisances with a known spread, as in the null, and pay their prior."""
    return float(fit.extra["criterion"])


def joint_fit(setting: Setting, obs: Observations, spread: ParameterSpread, use_speed: bool,
              effects: tuple[Component, ...], x_effects: NDArray[np.float64], null: UncertaintyNull,
              own_values: dict[str, float] | None = None, bias: NDArray[np.complex128] | None = None) -> FitResult:
    """Effects ``effects`` with every uncertain parameter fitted beside them under its prior (MAP).

    The hypothesis "these effects, on a bicycle whose parameters are off within their stated
    uncertainty": the null (:func:`uncertainty_null`) with the effects added. Its effects' sizes
    are net of the parameter spread (a search fit holds the parameters at their stated values,
    so whatever the parameters do leaks into the effect's size or into another effect), and its
    criterion (:func:`joint_criterion`) is the null's plus ``k ln n`` for the effects' parameters,
    so the two compare directly.

    The uncertain parameters start from the best (criterion) of the null's values, the linear
    MAP step from the effects' own residuals (the null's parameters may have absorbed part of
    what the effect does), the null itself (the effects at their neutral values, where they
    have one) and the search fit's own values (``own_values``, the others at their
    stated values); fitted with the search fit's estimator bias (not the null's: the bias
    depends on the effects), then refitted once with the joint model's own.

    Parameters
    ----------
    setting, obs, spread, use_speed
        As for :func:`uncertainty_null`.
    effects : tuple of Component
        The candidate's effects (:func:`effect_components`), non-empty.
    x_effects : ndarray
        Their start values (a search fit's), contract units.
    null : UncertaintyNull
        The fitted null (its values and estimator bias start the fit).
    own_values : dict of str to float, optional
        The search fit's values of the uncertain parameters it fitted (SI units).
    bias : ndarray, optional
        The estimator bias to start with (the search fit's, under its own model); default: under
        the effects at ``x_effects`` on the nominal bicycle.

    Returns
    -------
    FitResult
        Hypothesis ``effects + one parameter error per spread.names``; ``extra["criterion"]``,
        ``extra["n_effects"]`` (how many leading components are the effects) and ``extra["bias"]``.
    """
    plant = setting.nominal
    nuisances = tuple(Component.parameter_error(plant, n) for n in spread.names)
    hyp = Hypothesis(tuple(effects) + nuisances)
    bare = Hypothesis(tuple(effects))
    x_eff = np.asarray(x_effects, dtype=float)
    # like for like from the start: the estimator's bias depends strongly on the effects (a
    # motor gain or a gyro scale moves the weave estimator's bias as much as the effect itself)
    bias = estimator_bias(setting, bare.model(x_eff), obs) if bias is None else bias
    lo = np.array([c.lower[0] for c in nuisances])
    hi = np.array([c.upper[0] for c in nuisances])
    r_eff = residuals(obs, predict(setting, bare.model(x_eff), obs, bias), use_speed)
    d = spread.linear_map(r_eff)
    linear = np.clip(np.array([plant[n] + d[j] * spread.sigma[j] for j, n in enumerate(spread.names)]), lo, hi)
    from_null = np.array([null.values[n] for n in spread.names])
    cost = _map_cost(setting, obs, hyp, bias, use_speed)
    starts = [np.concatenate([x_eff, linear]), np.concatenate([x_eff, from_null])]
    neutral = [EFFECT_TYPES[c.effect].NEUTRAL.get(key) for c in effects for key in c.keys]
    if all(v is not None for v in neutral):  # the null itself, so the joint fit is never worse than it
        starts.append(np.concatenate([np.array(neutral, dtype=float), from_null]))
    if own_values:  # the search's own point: the joint fit is then never worse than the search fit
        index = {n: j for j, n in enumerate(spread.names)}
        at_fit = np.array([plant[n] for n in spread.names])
        for name, value in own_values.items():
            at_fit[index[name]] = float(np.clip(value, lo[index[name]], hi[index[name]]))
        starts.append(np.concatenate([x_eff, at_fit]))
    x0 = min(starts, key=cost)
    fit = fit_hypothesis(setting, obs, hyp, bias=bias, use_speed=use_speed, start=x0, max_nfev=JOINT_MAX_NFEV)
    fit.extra["bias"] = bias
    for _ in range(JOINT_BIAS_ROUNDS):
        own = estimator_bias(setting, hyp.model(fit.x), obs)
        refit = fit_hypothesis(setting, obs, hyp, bias=own, use_speed=use_speed, start=fit.x, max_nfev=JOINT_MAX_NFEV)
        refit.extra["bias"] = own
        if refit.chi2 + refit.prior > fit.chi2 + fit.prior and fit.feasible:
            break
        settled = fit.chi2 + fit.prior - (refit.chi2 + refit.prior) < 1.0
        fit = refit
        if settled:
            break
    k = bare.n_parameters
    fit.extra["criterion"] = float(fit.chi2 + fit.prior + k * math.log(max(fit.n_obs, 1)))
    fit.extra["n_effects"] = len(effects)
    fit.extra["k_effects"] = k
    return fit


def parameters_matter(spread: ParameterSpread, r: NDArray[np.float64], k: int) -> bool:
    """Whether the plant's parameters, moved within their stated uncertainty, would explain
    significantly more of what a fit with ``k`` free parameters leaves (its standardised
    residuals ``r``), linearised: the spread's gain ``r'r - r' (I + J J')^-1 r``, tempered by
    the noise scale left beyond the spread, exceeds the spread's effective number of parameters
    (what it gains on noise alone, on average) by :data:`PARAMETERS_MATTER`. If not, the
    parameters at their stated values are consistent with the fit and its sizes stand; if so,
    its effects are refitted with the parameters beside them (:func:`joint_fit`)."""
    rest = spread.whitened(r)
    m = spread.effective_parameters()
    s2 = _per_dof(rest, r.size - m - k)
    return bool((float(r @ r) - rest) / s2 > m + PARAMETERS_MATTER)


def _per_dof(chi2: float, dof: float) -> float:
    """``chi2 / dof`` clipped to [:data:`NOISE_FLOOR`, 1] (1 when ``dof <= 1``): the noise scale
    by which chi-square differences are tempered (see :func:`noise_scale`)."""
    return float(np.clip(chi2 / dof, NOISE_FLOOR, 1.0)) if dof > 1 else 1.0


def noise_scale(fits: Sequence[FitResult], spread: ParameterSpread) -> float:
    """The standardised residuals' variance as the best of ``fits`` leaves them: its chi-square
    per degree of freedom (``n`` less the spread's effective parameters and its effects' ones),
    clipped to [:data:`NOISE_FLOOR`, 1].

    The residuals are standardised by the trial-to-trial scatter of the recordings; where the
    best model leaves them smaller than that (per degree of freedom below 1, as on simulated
    bicycles, whose windows' means scatter less than single windows), chi-square differences
    under-count the evidence by that factor. Above 1 the excess is a model's misfit, not noise,
    and nothing is rescaled (the thesis recordings: per degree of freedom in the tens).
    """
    best = min(fits, key=lambda f: f.chi2)
    return _per_dof(best.chi2, best.n_obs - spread.effective_parameters() - best.extra.get("k_effects", 0))


def joint_margin(null: UncertaintyNull, fit: FitResult, s2: float) -> float:
    """How much better the joint fit ``fit`` explains the recordings than the null, chi-square
    units tempered by the noise scale ``s2`` (:func:`noise_scale`): ``(chi2_null - chi2) / s2 +
    prior_null - prior - k ln n``, ``k`` its effects' free parameters. Positive: the effects
    explain more than the parameters within their stated uncertainty can."""
    k = fit.extra.get("k_effects", 0)
    return float((null.fit.chi2 - fit.chi2) / s2 + null.fit.prior - fit.prior - k * math.log(max(fit.n_obs, 1)))


def spread_shares(spread: ParameterSpread) -> dict[str, float]:
    """Each parameter's share of the predicted spread (sum over observations of its squared
    standardised one-sigma effect), largest first; sums to 1."""
    power = np.sum(spread.J**2, axis=0)
    total = float(power.sum()) or 1.0
    order = np.argsort(-power)
    return {spread.names[j]: float(power[j] / total) for j in order}


def component_checks(setting: Setting, obs: Observations, fit: FitResult, spread: ParameterSpread | None,
                     use_speed: bool) -> list[dict[str, Any]]:
    """Per component of ``fit``: is it within the plant's stated parameter uncertainty?

    A parameter error with a stated uncertainty is within when its value is at most
    :data:`~refbike.diagnosis.prior.IMPLAUSIBLE_SIGMAS` from the stated one (else implausible:
    re-measure it). Any other component is within when its signature (the standardised
    residuals without it minus with it, the other components kept) leaves less than
    :data:`WITHIN_CRITERION` beyond the parameter spread: the parameters could do what it does.

    Returns
    -------
    list of dict
        ``label``, ``within_parameter_uncertainty`` (bool), and ``sigmas`` (parameter errors
        with a stated uncertainty) or ``beyond_spread`` / ``signature`` (chi-square units).
    """
    plant = setting.nominal
    comps = fit.hypothesis.components
    parts = fit.hypothesis.split(fit.x)
    bias = fit.extra.get("bias")
    out: list[dict[str, Any]] = []
    r_fit = None
    for j, (comp, values) in enumerate(zip(comps, parts)):
        entry: dict[str, Any] = {"label": comp.label}
        z = sigmas_from_stated(plant, comp.keys[0], float(values[0])) if comp.effect == "parameter_error" else None
        if z is not None:
            entry["sigmas"] = float(z)
            entry["within_parameter_uncertainty"] = bool(abs(z) <= IMPLAUSIBLE_SIGMAS)
        elif spread is not None:
            if r_fit is None:
                r_fit = residuals(obs, predict(setting, fit.hypothesis.model(fit.x), obs, bias), use_speed)
            rest = Hypothesis(comps[:j] + comps[j + 1:])
            x_rest = np.concatenate([np.asarray(p, dtype=float) for i, p in enumerate(parts) if i != j]) \
                if len(comps) > 1 else np.zeros(0)
            r_without = residuals(obs, predict(setting, rest.model(x_rest), obs, bias), use_speed)
            s = r_without - r_fit
            beyond = spread.whitened(s)
            entry["signature"] = float(s @ s)
            entry["beyond_spread"] = beyond
            entry["within_parameter_uncertainty"] = bool(beyond < WITHIN_CRITERION)
        else:
            continue
        out.append(entry)
    return out


def describe_value(plant: ParameterSet, name: str, value: float) -> str:
    """``"IBxx = 1.9 kg m^2 instead of 1.64 (+0.4 sigma)"``."""
    z = sigmas_from_stated(plant, name, value)
    unit = UNITS.get(name, "")
    tail = f" ({z:+.1f} sigma)" if z is not None and math.isfinite(z) else ""
    return f"{name} = {value:.4g} {unit} instead of {plant[name]:.4g}{tail}".replace("  ", " ")


def null_sentence(plant: ParameterSet, null: UncertaintyNull, shares: Mapping[str, float], nominal: FitResult,
                  max_named: int = 3) -> tuple[str, list[str]]:
    """The sentence of the ``within_parameter_uncertainty`` verdict and the parameters it names.

    Names the parameters that account for most of what the null fit explains (at most
    ``max_named``, until 90 % of it), with their fitted values in sigmas, and the parameter
    whose re-measurement would shrink the predicted spread most.
    """
    named: list[str] = []
    acc = 0.0
    for name, c in sorted(null.contribution.items(), key=lambda kv: -kv[1]):
        if len(named) == max_named or (named and acc >= 0.9):
            break
        named.append(name)
        acc += c
    before, after = nominal.errors, null.fit.errors
    change = ", ".join(f"{k.replace('_', ' ')} {before[k]:.2f} -> {after[k]:.2f}" for k in sorted(after) if k in before)
    values = "; ".join(describe_value(plant, n, null.values[n]) for n in named)
    top = next(iter(shares), None)
    remeasure = (f" Re-measuring {top} would shrink the predicted spread most (it carries {shares[top]:.0%} of it)."
                 if top is not None else "")
    return (f"The mismatch is within the plant's stated parameter uncertainty: {values} would account for what "
            f"was seen ({change}), and no effect explains the recordings significantly better.{remeasure}", named)
