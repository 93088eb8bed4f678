"""The model search: which combinations of effects explain the observations best.

:func:`search` fits every single effect (parameter errors screened by a linearised step first),
then all pairs of the best singles, then grows the best model greedily while the BIC keeps
falling by more than :data:`SIGNIFICANT_BIC`. The best few are refitted with the estimator's own
bias (predictions through the same weave fit as the recordings), and the winner is reduced to
its smallest sub-model that is not significantly worse.

Each stage's fits are independent of one another: a stage hands them to a :class:`FitRunner`
as tasks (module-level functions of the setting, the observations and the task's arguments), so
they run one after the other in this process (:class:`SerialRunner`) or as Dask tasks on a
cluster (:class:`refbike.diagnosis.cluster.DaskRunner`), with the same results.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from .fitting import Component, FitResult, Hypothesis, fit_hypothesis, residuals
from .observations import Observations
from .predict import Setting, estimator_bias, predict
from .prior import sigmas_from_stated, symmetric_sigma

__all__ = ["SIGNIFICANT_BIC", "Cancelled", "Progress", "Pending", "FitRunner", "SerialRunner", "SearchResult", "search",
           "speed_evidence", "fit_l4l", "task_cost"]

#: a model must lower the BIC by this much to count as an explanation (strong evidence)
SIGNIFICANT_BIC = 10.0
N_BEST_SINGLES = 6
N_PARAMETER_FITS = 6
#: parameter errors kept by the screening at each growth step
N_GROWTH_PARAMETERS = 4
#: the largest model the search builds
MAX_COMPONENTS = 5
#: leaders refitted with their own estimator bias
N_LEADERS = 3
#: like-for-like rounds: refit with the estimator bias of the last fit while the parameters still
#: move by more than this share of their 95 % half-width, at most MAX_BIAS_ROUNDS times
BIAS_SETTLED = 0.2
MAX_BIAS_ROUNDS = 3

#: ``progress(fraction 0..1, message)``
Progress = Callable[[float, str], None]
#: a task: ``fn(setting, observations, *args)``
Task = Callable[..., Any]


class Cancelled(Exception):
    """The caller asked the diagnosis to stop."""


class Pending(Protocol):
    """One submitted task (:meth:`FitRunner.submit`)."""

    def result(self) -> Any:
        """The task's value (waits for it); re-raises its exception."""

    def cancel(self) -> None:
        """Drop the task (its value is not wanted)."""


class FitRunner(Protocol):
    """Runs a stage's independent fits and reports progress (and checks for a cancel) per fit."""

    def submit(self, fn: Task, task: tuple[Any, ...]) -> Pending:
        """``fn(setting, obs, *task)``, run beside the maps that follow until its ``result()`` is
        asked for (a long fit that does not depend on them overlaps with them)."""

    def step(self, fraction: float, message: str) -> None:
        """Report progress; raises :class:`Cancelled` when the caller asked to stop."""

    def map(self, fn: Task, tasks: Sequence[tuple[Any, ...]], labels: Sequence[str],
            span: tuple[float, float]) -> list[Any]:
        """``[fn(setting, obs, *task) for task in tasks]``, progress mapped into ``span``."""


class SerialRunner:
    """Every fit in this process, one after the other.

    Parameters
    ----------
    setting : Setting
    obs : Observations
    progress : callable(fraction, message), optional
    cancelled : callable() -> bool, optional
        Checked before each fit.
    """

    def __init__(self, setting: Setting, obs: Observations, progress: Progress | None = None,
                 cancelled: Callable[[], bool] | None = None) -> None:
        self.setting, self.obs = setting, obs
        self._progress, self._cancelled = progress, cancelled

    def step(self, fraction: float, message: str) -> None:
        if self._cancelled is not None and self._cancelled():
            raise Cancelled("diagnosis cancelled")
        if self._progress is not None:
            self._progress(fraction, message)

    def map(self, fn: Task, tasks: Sequence[tuple[Any, ...]], labels: Sequence[str],
            span: tuple[float, float]) -> list[Any]:
        lo, hi = span
        out = []
        for i, (task, label) in enumerate(zip(tasks, labels)):
            self.step(lo + (hi - lo) * i / max(len(tasks), 1), label)
            out.append(fn(self.setting, self.obs, *task))
        return out

    def submit(self, fn: Task, task: tuple[Any, ...]) -> Pending:
        return _Deferred(fn, self.setting, self.obs, task)


class _Deferred:
    """A task run in this process when its value is first asked for (never, if cancelled)."""

    def __init__(self, fn: Task, setting: Setting, obs: Observations, task: tuple[Any, ...]) -> None:
        self._call: Callable[[], Any] | None = lambda: fn(setting, obs, *task)
        self._value: Any = None

    def result(self) -> Any:
        if self._call is not None:
            self._value, self._call = self._call(), None
        return self._value

    def cancel(self) -> None:
        self._call = None


def task_cost(task: tuple[Any, ...]) -> float:
    """A rough relative cost of a fit task (its hypothesis first), so a cluster can start the
    longest first: parameters to difference, and tyre slip (whose estimator bias is taken from
    every window) and Coulomb friction (one loop per Bode window) cost more per evaluation."""
    hyp = task[0] if task and isinstance(task[0], Hypothesis) else None
    if hyp is None:
        return 0.0
    effects = {c.effect for c in hyp.components}
    return (1.0 + hyp.n_parameters) * (4.0 if "tire_lateral_slip" in effects else 1.0) \
        * (2.0 if "steer_coulomb_friction" in effects else 1.0)


def speed_evidence(obs: Observations) -> bool:
    """Whether the logged sensor speed differs measurably from the treadmill speed."""
    if obs.speed_true.size < 3:
        return False
    diff = obs.speed_logged - obs.speed_true
    se = obs.scatter["speed"] / math.sqrt(diff.size)
    return bool(abs(diff.mean()) > max(5 * se, 0.02) or np.std(diff) > 3 * obs.scatter["speed"]
                and abs(np.polyfit(obs.speed_true, diff, 1)[0]) > 0.01)


def screen_parameters(setting: Setting, obs: Observations, comps: Sequence[Component], use_speed: bool,
                      bias: NDArray[np.complex128], base: FitResult | None = None,
                      keep: int = N_PARAMETER_FITS) -> list[Component]:
    """Keep the parameter errors whose linearised best step (from ``base``) lowers chi-square the most."""
    base_hyp = base.hypothesis if base is not None else Hypothesis(())
    base_x = list(base.x) if base is not None else []
    r0 = residuals(obs, predict(setting, base_hyp.model(base_x), obs, bias), use_speed)
    scored = []
    for comp in comps:
        x0 = np.array(comp.start)
        h = 1e-3 * (comp.upper[0] - comp.lower[0])
        trial = Hypothesis(base_hyp.components + (comp,))
        r1 = residuals(obs, predict(setting, trial.model(base_x + [x0[0] + h]), obs, bias), use_speed)
        j = (r1 - r0) / h
        # with a stated uncertainty, the step and its gain under the fit's Gaussian prior (MAP)
        sigma = symmetric_sigma(setting.nominal, comp.keys[0])
        curvature = 1.0 / sigma**2 if sigma > 0 else 0.0
        step = -float(j @ r0) / max(float(j @ j) + curvature, 1e-300)
        step = float(np.clip(x0[0] + step, comp.lower[0], comp.upper[0]) - x0[0])
        z = sigmas_from_stated(setting.nominal, comp.keys[0], x0[0] + step)
        gain = float(r0 @ r0 - np.sum((r0 + j * step) ** 2)) - (z**2 if z is not None else 0.0)
        scored.append((gain, comp))
    scored.sort(key=lambda s: -s[0])
    return [c for _, c in scored[:keep]]


def fit_l4l(setting: Setting, obs: Observations, hyp: Hypothesis, bias: NDArray[np.complex128], use_speed: bool,
            start: Sequence[float] | None = None) -> FitResult:
    """Fit, pass the fitted model through the estimators, refit with its own bias; repeat while
    the refit still moves the parameters (the bias depends on them: strongly where fast modes
    ring in the windows, as with tyre slip)."""
    fit = fit_hypothesis(setting, obs, hyp, bias=bias, use_speed=use_speed, start=start)
    own = bias
    for _ in range(MAX_BIAS_ROUNDS):
        own = estimator_bias(setting, hyp.model(fit.x), obs)
        refit = fit_hypothesis(setting, obs, hyp, bias=own, use_speed=use_speed, start=fit.x)
        half = np.maximum((refit.ci95[:, 1] - refit.ci95[:, 0]) / 2, 1e-12) if refit.ci95.size else np.ones(0)
        moved = float(np.max(np.abs(refit.x - fit.x) / half)) if half.size else 0.0
        fit = refit
        if moved < BIAS_SETTLED:
            break
    fit.extra["bias"] = own
    return fit


def _fit_task(setting: Setting, obs: Observations, hyp: Hypothesis, bias: NDArray[np.complex128], use_speed: bool,
              start: Sequence[float] | None, max_nfev: int | None) -> FitResult:
    return fit_hypothesis(setting, obs, hyp, bias=bias, use_speed=use_speed, start=start, max_nfev=max_nfev)


def _leader_task(setting: Setting, obs: Observations, hyp: Hypothesis, x: NDArray[np.float64], use_speed: bool) -> FitResult:
    """Refit with the estimator bias under the model itself (more windows per condition)."""
    bias = estimator_bias(setting, hyp.model(x), obs, per_condition=12)
    leader = fit_hypothesis(setting, obs, hyp, bias=bias, use_speed=use_speed, start=x)
    leader.extra["bias"] = bias
    return leader


@dataclass(frozen=True, eq=False)
class SearchResult:
    """What the search found: the refitted leaders (the winner first) and every other fit, by BIC."""

    leaders: list[FitResult]
    ranked: list[FitResult]


def _by_bic(fits: Sequence[FitResult]) -> list[FitResult]:
    return sorted((f for f in fits if f.feasible), key=lambda f: f.bic)


def _singles(runner: FitRunner, setting: Setting, obs: Observations, comps: Sequence[Component],
             bias0: NDArray[np.complex128], use_speed: bool) -> list[FitResult]:
    others = [c for c in comps if c.effect != "parameter_error"]
    runner.step(0.1, "screening parameter errors")
    params = screen_parameters(setting, obs, [c for c in comps if c.effect == "parameter_error"], use_speed, bias0)
    todo = others + params
    fits = runner.map(fit_l4l, [(Hypothesis((c,)), bias0, use_speed) for c in todo],
                      [f"fitting {c.label}" for c in todo], (0.1, 0.45))
    return _by_bic(fits)


def _pairs(runner: FitRunner, singles: Sequence[FitResult], use_speed: bool) -> list[FitResult]:
    top = singles[:N_BEST_SINGLES]
    pairs = [(a, b) for i, a in enumerate(top) for b in top[i + 1:]
             if a.hypothesis.components[0].effect != b.hypothesis.components[0].effect
             or a.hypothesis.components[0].effect == "parameter_error"]
    tasks = [(Hypothesis(a.hypothesis.components + b.hypothesis.components), a.extra["bias"], use_speed,
              np.concatenate([a.x, b.x])) for a, b in pairs]
    return runner.map(fit_l4l, tasks, [f"fitting {a.hypothesis.label} + {b.hypothesis.label}" for a, b in pairs],
                      (0.45, 0.75))


def _grow(runner: FitRunner, setting: Setting, obs: Observations, best: FitResult, comps: Sequence[Component],
          use_speed: bool) -> list[FitResult]:
    """Grow ``best`` one component at a time while that lowers the BIC significantly; the fits made."""
    others = [c for c in comps if c.effect != "parameter_error"]
    params = [c for c in comps if c.effect == "parameter_error"]
    grown: list[FitResult] = []
    rounds = max(MAX_COMPONENTS - len(best.hypothesis.components), 1)
    while len(best.hypothesis.components) < MAX_COMPONENTS:
        # each possible round its own share of 0.75-0.85, so progress moves while the model grows
        k = len(grown)
        span = (0.75 + 0.1 * k / rounds, 0.75 + 0.1 * (k + 1) / rounds)
        # every other effect, and the parameter errors that look best given the current model
        labels = {c.label for c in best.hypothesis.components}
        effects = {c.effect for c in best.hypothesis.components if c.effect != "parameter_error"}
        bias = best.extra["bias"]
        extra = [c for c in others if c.label not in labels and c.effect not in effects]
        extra += screen_parameters(setting, obs, [c for c in params if c.label not in labels], use_speed, bias,
                                   base=best, keep=N_GROWTH_PARAMETERS)
        tasks = [(Hypothesis(best.hypothesis.components + (c,)), bias, use_speed, np.concatenate([best.x, c.start]), 12)
                 for c in extra]
        trial = _by_bic(runner.map(_fit_task, tasks, [f"trying {best.hypothesis.label} + {c.label}" for c in extra],
                                   span))
        if not trial or trial[0].bic > best.bic - SIGNIFICANT_BIC:
            break
        cand = fit_l4l(setting, obs, trial[0].hypothesis, bias, use_speed, start=trial[0].x)
        grown.append(cand)
        if cand.bic > best.bic - SIGNIFICANT_BIC or not cand.feasible:
            break
        best = cand
    return grown


def _leaders(runner: FitRunner, fits: Sequence[FitResult], use_speed: bool) -> list[FitResult]:
    """The best few distinct models refitted through the weave estimator under each of them."""
    chosen: list[FitResult] = []
    for f in fits:
        if f.hypothesis.label not in {c.hypothesis.label for c in chosen}:
            chosen.append(f)
        if len(chosen) == N_LEADERS:
            break
    runner.step(0.85, "refitting the leaders through the weave estimator")
    leaders = runner.map(_leader_task, [(f.hypothesis, f.x, use_speed) for f in chosen],
                         [f"refitting {f.hypothesis.label}" for f in chosen], (0.85, 0.9))
    return sorted(leaders, key=lambda f: f.bic)


def _without_each(runner: FitRunner, best: FitResult, use_speed: bool) -> list[FitResult]:
    """The winner refitted without each of its components in turn, from its own solution.

    The sub-models met during the search were fitted from other starts (and a growth step's
    gain can come from re-optimising the other components rather than from the new one, which
    then sits at its neutral value): warm-started, they show what each component really adds.
    """
    comps = best.hypothesis.components
    if len(comps) < 2:
        return []
    parts = best.hypothesis.split(best.x)
    tasks = []
    for j in range(len(comps)):
        start = np.concatenate([np.asarray(p, dtype=float) for i, p in enumerate(parts) if i != j])
        tasks.append((Hypothesis(comps[:j] + comps[j + 1:]), best.extra.get("bias"), use_speed, start, None))
    fits = runner.map(_fit_task, tasks, [f"refitting without {c.label}" for c in comps], (0.9, 0.9))
    return [f for f in fits if f.feasible]


def _parsimonious(best: FitResult, fits: Sequence[FitResult]) -> FitResult:
    """The smallest sub-model of ``best`` that is not significantly worse (backward elimination)."""
    mine = {c.label for c in best.hypothesis.components}
    subs = [f for f in fits if {c.label for c in f.hypothesis.components} < mine
            and f.bic < best.bic + SIGNIFICANT_BIC]
    if not subs:
        return best
    return min(subs, key=lambda f: (len(f.hypothesis.components), f.bic))


def _simplest_first(runner: FitRunner, setting: Setting, obs: Observations, leaders: list[FitResult],
                    fits: Sequence[FitResult], use_speed: bool) -> list[FitResult]:
    """The leaders with the winner replaced by its smallest sufficient sub-model, which leads."""
    runner.step(0.9, "dropping components the winner does not need")
    simplest = _parsimonious(leaders[0], leaders + list(fits) + _without_each(runner, leaders[0], use_speed))
    if simplest is leaders[0]:
        return leaders
    if simplest not in leaders:
        simplest = _leader_task(setting, obs, simplest.hypothesis, simplest.x, use_speed)
        simplest.extra.pop("bias")
    return [simplest] + [f for f in leaders if f.hypothesis.label != simplest.hypothesis.label]


def search(runner: FitRunner, setting: Setting, obs: Observations, comps: Sequence[Component],
           bias0: NDArray[np.complex128], use_speed: bool,
           on_fits: Callable[[Sequence[FitResult]], None] | None = None) -> SearchResult:
    """Search the explanations made of ``comps`` (see the module docstring).

    Parameters
    ----------
    runner : FitRunner
        Where the independent fits of each stage run.
    setting : Setting
    obs : Observations
    comps : sequence of Component
        The single components on offer (:func:`refbike.diagnosis.fitting.single_components`).
    bias0 : ndarray
        The estimator bias under the nominal model.
    use_speed : bool
        Whether the logged speed enters the fit (:func:`speed_evidence`).
    on_fits : callable(fits), optional
        Called with every fit so far, by BIC, after the pairs and again once the model has grown
        (before the leaders are refitted), so a caller can submit work that needs them to run
        beside the stages that follow.
    """
    singles = _singles(runner, setting, obs, comps, bias0, use_speed)
    fits = _by_bic(list(singles) + _pairs(runner, singles, use_speed))
    if on_fits is not None:
        on_fits(fits)
    fits = sorted(fits + _grow(runner, setting, obs, fits[0], comps, use_speed), key=lambda f: f.bic)
    if on_fits is not None:
        on_fits(fits)
    leaders = _simplest_first(runner, setting, obs, _leaders(runner, fits, use_speed), fits, use_speed)
    labels = {f.hypothesis.label for f in leaders}
    return SearchResult(leaders, leaders + [f for f in fits if f.hypothesis.label not in labels])
