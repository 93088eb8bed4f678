"""Hypotheses, their joint fit to every observation, and the penalised criterion that ranks them.

A hypothesis is one or more *components*, each an effect of the contract's vocabulary with its
free parameters, start values and physical bounds (those of the effect's class in
:mod:`refbike.diagnosis.effects`). :func:`fit_hypothesis` fits all components
at once to all observations of both controller states (robust least squares on residuals
standardised by the trial-to-trial scatter), and returns the parameters, 95 % intervals from the
Jacobian, the robust chi-square and BIC = chi2 + prior + k ln n.

A parameter error of a parameter whose stated uncertainty the plant gives
(:mod:`refbike.diagnosis.prior`) is fitted with that uncertainty as a Gaussian prior (MAP): one
more residual per such component, ``z`` = sigmas from the stated value, shaped so that the robust
loss counts it as exactly ``z**2``. The prior is part of ``bic``, the criterion the search ranks
by, so a value many sigmas outside its measured range needs that much more evidence. Without a
stated uncertainty nothing changes (no prior row, ``prior = 0``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from refbike.dynamics.feasibility import check_feasibility
from refbike.dynamics.parameters import REQUIRED_NAMES, ParameterSet

from .effects import EFFECT_TYPES, MOTOR_SCOPES, Effect, ParameterErrorEffect, make_effect
from .observations import Observations
from .perturbation import perturbation
from .predict import Model, Prediction, Setting, error_measures, phase_residuals, predict
from .prior import sigmas_from_stated

__all__ = ["Component", "Hypothesis", "FitResult", "single_components", "fit_hypothesis", "residuals", "LOSS_SCALE",
           "prior_terms", "prior_rows", "robust_chi2"]

#: residuals beyond this many scatter units count linearly (soft L1), so outlying windows cannot dominate
LOSS_SCALE = 3.0


@dataclass(frozen=True)
class Component:
    """One effect with free parameters.

    Attributes
    ----------
    effect : str
        Contract name, e.g. ``"steer_viscous_friction"`` or ``"parameter_error"``.
    keys : tuple of str
        Parameter names in the contract (for ``parameter_error``: the benchmark parameter).
    start, lower, upper : tuple of float
        Start values and hard bounds (contract units).
    scope : str
        ``motor_torque_gain`` only: what the factor scales (``all`` or ``except_sil``).
    """

    effect: str
    keys: tuple[str, ...]
    start: tuple[float, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    scope: str = "all"

    @property
    def label(self) -> str:
        if self.effect == "parameter_error":
            return f"parameter_error({self.keys[0]})"
        if self.effect == "motor_torque_gain" and self.scope != "all":
            return f"motor_torque_gain[{self.scope}]"
        return self.effect

    def make(self, values: Sequence[float]) -> Effect:
        return make_effect(self.effect, dict(zip(self.keys, map(float, values))), scope=self.scope)

    @classmethod
    def of(cls, effect: type[Effect], scope: str = "all") -> Component:
        """The component of an effect class, with its start and bounds."""
        keys = tuple(effect.BOUNDS)
        return cls(effect.name, keys, tuple(effect.START[k] for k in keys), tuple(effect.BOUNDS[k][0] for k in keys),
                   tuple(effect.BOUNDS[k][1] for k in keys), scope=scope)

    @classmethod
    def parameter_error(cls, nominal: ParameterSet, name: str) -> Component:
        """The component of an error in parameter ``name`` of the nominal plant."""
        lo, hi = ParameterErrorEffect.bounds_for(nominal, name)
        return cls("parameter_error", (name,), (ParameterErrorEffect.start_for(nominal, name),), (lo,), (hi,))


@dataclass(frozen=True)
class Hypothesis:
    """A model made of components (fitted jointly)."""

    components: tuple[Component, ...]

    @property
    def label(self) -> str:
        return " + ".join(c.label for c in self.components) or "nominal"

    @property
    def n_parameters(self) -> int:
        return sum(len(c.keys) for c in self.components)

    def split(self, x: Sequence[float]) -> list[Sequence[float]]:
        out, i = [], 0
        for c in self.components:
            out.append(x[i:i + len(c.keys)])
            i += len(c.keys)
        return out

    def model(self, x: Sequence[float]) -> Model:
        effects = [c.make(v) for c, v in zip(self.components, self.split(x))]
        p = perturbation(effects)
        scope = next((c.scope for c in self.components if c.effect == "motor_torque_gain"), "all")
        return Model(perturbation=p, coulomb=p.coulomb, motor_scope=scope)


def single_components(nominal: ParameterSet, parameters: Sequence[str] | None = None) -> list[Component]:
    """Every single-effect component of the vocabulary (a motor torque factor once per scope).

    Parameter errors are offered for ``parameters`` (default: every parameter of the linear
    model except g).
    """
    comps = []
    for effect in EFFECT_TYPES.values():
        if effect is not ParameterErrorEffect:
            scopes = MOTOR_SCOPES if effect.name == "motor_torque_gain" else ("all",)
            comps += [Component.of(effect, scope) for scope in scopes]
    names = [n for n in (parameters or REQUIRED_NAMES) if n != "g"]
    return comps + [Component.parameter_error(nominal, name) for name in names]


def residuals(obs: Observations, pred: Prediction, use_speed: bool) -> NDArray[np.float64]:
    """Standardised residuals (observed - predicted) / scatter, all observations stacked: weave
    sigma and omega, Bode gains, Bode phases, and the logged speed when ``use_speed``."""
    sc, m = obs.scatter, obs.values
    parts = [
        (m["sigma"] - pred.sigma) / sc["sigma"],
        (m["omega"] - pred.omega) / sc["omega"],
        (m["lean_rate_db"] - pred.lean_rate_db) / sc["bode_db"],
        (m["fork_angle_db"] - pred.fork_angle_db) / sc["bode_db"],
    ]
    phases = phase_residuals(obs, pred)
    if phases is not None:  # a window without a measured phase contributes 0
        parts += [np.nan_to_num(d / obs.phase_scatter, nan=0.0) for d in phases]
    if use_speed:
        parts.append((obs.speed_logged - pred.speed_logged) / sc["speed"])
    r = np.concatenate(parts)
    return np.where(np.isfinite(r), r, 50.0)


def robust_chi2(r: NDArray[np.float64]) -> float:
    """Twice scipy's soft-L1 cost: ~ chi-square for small residuals, linear beyond LOSS_SCALE."""
    z = (r / LOSS_SCALE) ** 2
    return float(2 * LOSS_SCALE**2 * np.sum(np.sqrt(1 + z) - 1))


@dataclass(frozen=True, eq=False)  # identity: results hold arrays
class FitResult:
    """A fitted hypothesis.

    Attributes
    ----------
    hypothesis : Hypothesis
    x : ndarray
        Fitted parameters (concatenated over components).
    ci95 : ndarray, shape (k, 2)
    chi2 : float
        Robust chi-square of the standardised residuals (the data only).
    bic : float
        ``chi2 + prior + k ln n``.
    errors : dict
        The contract's error measures under this model (rad/s, dB).
    feasible : bool
        Whether a parameter error leaves a physically feasible bicycle.
    """

    hypothesis: Hypothesis
    x: NDArray[np.float64]
    ci95: NDArray[np.float64]
    chi2: float
    bic: float
    errors: dict[str, float]
    prediction: Prediction
    feasible: bool = True
    n_obs: int = 0
    extra: dict[str, Any] = field(default_factory=dict)
    #: the Gaussian prior's share of the criterion: sum of squared sigmas from the stated values
    prior: float = 0.0

    def effects(self) -> list[dict[str, Any]]:
        """The contract's ``effects`` list with parameters and 95 % intervals."""
        out = []
        for comp, values, ci in zip(self.hypothesis.components, self.hypothesis.split(self.x), self.hypothesis.split(self.ci95)):
            entry: dict[str, Any] = {"effect": comp.effect, "parameters": dict(zip(comp.keys, map(float, values))),
                                     "ci95": {k: [float(a), float(b)] for k, (a, b) in zip(comp.keys, ci)}}
            if comp.effect == "motor_torque_gain":
                entry["scope"] = comp.scope
            out.append(entry)
        return out


def prior_terms(nominal: ParameterSet, hypothesis: Hypothesis) -> list[tuple[int, str]]:
    """``(index in x, parameter)`` of each parameter error whose parameter has a stated uncertainty."""
    out, i = [], 0
    for c in hypothesis.components:
        if c.effect == "parameter_error" and sigmas_from_stated(nominal, c.keys[0], nominal[c.keys[0]]) is not None:
            out.append((i, c.keys[0]))
        i += len(c.keys)
    return out


def prior_rows(nominal: ParameterSet, terms: Sequence[tuple[int, str]], x: Sequence[float]) -> NDArray[np.float64]:
    """The prior's residual rows: ``z sqrt(1 + z^2 / (4 c^2))`` with ``z`` the sigmas from the
    stated value and ``c`` = :data:`LOSS_SCALE`, which the soft-L1 loss (:func:`robust_chi2`)
    turns back into exactly ``z**2``: the prior stays Gaussian under the robust loss."""
    z = np.array([sigmas_from_stated(nominal, name, x[i]) for i, name in terms], dtype=float)
    z = np.clip(z, -1e6, 1e6)
    return z * np.sqrt(1.0 + z**2 / (4 * LOSS_SCALE**2))


def fit_hypothesis(setting: Setting, obs: Observations, hypothesis: Hypothesis, *, bias: NDArray[np.complex128] | None = None,
                   use_speed: bool = False, start: Sequence[float] | None = None, max_nfev: int | None = None) -> FitResult:
    """Fit a hypothesis jointly to every observation (robust, bounded least squares)."""
    lo = np.array([v for c in hypothesis.components for v in c.lower], dtype=float)
    hi = np.array([v for c in hypothesis.components for v in c.upper], dtype=float)
    x0 = np.array(start if start is not None else [v for c in hypothesis.components for v in c.start], dtype=float)
    x0 = np.clip(x0, lo + 1e-9 * (hi - lo), hi - 1e-9 * (hi - lo))
    width = hi - lo

    terms = prior_terms(setting.nominal, hypothesis)

    def fun(x: NDArray[np.float64]) -> NDArray[np.float64]:
        r = residuals(obs, predict(setting, hypothesis.model(x), obs, bias), use_speed)
        return np.concatenate([r, prior_rows(setting.nominal, terms, x)]) if terms else r

    if hypothesis.n_parameters:
        # the scatter makes parameters meaningful to ~1e-3 of their range: no point polishing further
        sol = least_squares(fun, x0, bounds=(lo, hi), loss="soft_l1", f_scale=LOSS_SCALE, x_scale=width / 10,
                            diff_step=1e-4, ftol=1e-5, xtol=1e-5, gtol=1e-8,
                            max_nfev=max_nfev or 10 + 5 * hypothesis.n_parameters)
        x, r, J = sol.x, sol.fun, sol.jac
    else:
        x, r, J = x0, fun(x0), np.zeros((0, 0))
    prior = 0.0
    if terms:
        prior = robust_chi2(r[-len(terms):])
        r = r[:-len(terms)]
    chi2 = robust_chi2(r)
    n = r.size
    k = hypothesis.n_parameters
    ci = np.zeros((k, 2))
    if k:
        dof = max(n - k, 1)
        scale = max((chi2 + prior) / dof, 1.0)
        try:
            cov = np.linalg.pinv(J.T @ J) * scale
            half = 1.96 * np.sqrt(np.clip(np.diag(cov), 0, None))
        except np.linalg.LinAlgError:
            half = np.full(k, np.inf)
        ci = np.column_stack([x - half, x + half])
    model = hypothesis.model(x)
    pred = predict(setting, model, obs, bias)
    feasible = True
    if model.perturbation.plant_changes:
        feasible = check_feasibility(model.perturbation.true_plant(setting.nominal)).feasible
    return FitResult(hypothesis, x, ci, chi2, chi2 + prior + k * math.log(n), error_measures(obs, pred), pred, feasible, n,
                     prior=prior)
