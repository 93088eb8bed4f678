"""The diagnosis: locate the mismatch, search explanations, rank them, check the winner, report.

:func:`diagnose` returns the report of ``shared/spec/contracts.md`` section 4. It collects the
observations, fits the nominal model like for like (the weave estimator's bias under it),
locates the mismatch (:mod:`.localise`), runs the model search (:mod:`.search`), checks the
winner on held-out data (:mod:`.held_out`) and writes the report: the verdict, the ranking with
each model's sentence (every effect says itself, :meth:`~refbike.diagnosis.effects.Effect.sentence`),
the fit block and the measured-versus-predicted comparison the diagnosis page draws.

Verdicts: ``explained``, ``ambiguous`` and ``no_significant_mismatch`` (the contract's), and
``within_parameter_uncertainty``: the nominal model misses the recordings, but the plant's stated
parameter uncertainty accounts for it (:mod:`.uncertainty`, :func:`_within_uncertainty`): the
null hypothesis "nominal within its stated uncertainty" explains the recordings at least about as
well as the best model and none of the best model's effects does what the parameters could not,
or the best model is made of parameter errors only, each within
:data:`~refbike.diagnosis.prior.IMPLAUSIBLE_SIGMAS` of its stated value. The sentence of that verdict names the parameters whose uncertainty could account
for what was seen and whose re-measurement would shrink the predicted spread most.

Where the parameter spread explains significantly more of what the search's winner leaves
(:func:`~refbike.diagnosis.uncertainty.parameters_matter`: the bicycle's parameters are off,
within their uncertainty or not), the candidate effects (the winner's, then the best single
effects) are refitted with every uncertain parameter beside them under its prior
(:func:`~refbike.diagnosis.uncertainty.joint_fit`): a search fit holds the parameters at their
stated values, so what they do leaks into the effect's size or into another effect. Those joint
fits then decide: an effect is named when its joint fit beats the null by
:data:`SIGNIFICANT_BIC` (:func:`~refbike.diagnosis.uncertainty.joint_margin`, chi-square
tempered by the noise scale the best model leaves), sized by that fit, and the report's ranking
leads with the joint fits (``parameters_within_uncertainty`` beside their effects); when none
does, the verdict is ``within_parameter_uncertainty``. The held-out checks stay those of the
search's winner.

With a stated uncertainty the report adds ``parameter_uncertainty`` (see
:func:`_uncertainty_block`), the mismatch statements ``parameter_spread`` and
``z_with_uncertainty``, and each parameter error of the ranking ``sigmas`` and ``implausible``
(beyond 2 sigma, and the explanation says "implausible against the measured value: re-measure
NAME"). A plant without stated uncertainties gets the report exactly as before.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from refbike.dynamics.controllers import ModelMatching, SilController, SilOnly
from refbike.dynamics.matching import solve_reference
from refbike.trials.analysis import ExperimentAnalysis
from refbike.trials.manifest import Experiment

from .cluster import DaskRunner
from .discrete import discrete_bode, discrete_weave, sampled_loop
from .fitting import FitResult, Hypothesis, fit_hypothesis, residuals, single_components
from .held_out import held_out
from .localise import localise
from .observations import Observations, collect_observations
from .predict import Model, Prediction, Setting, estimator_bias
from .prior import IMPLAUSIBLE_SIGMAS, sigmas_from_stated, stated_sigma
from .search import SIGNIFICANT_BIC, Cancelled, FitRunner, Pending, Progress, SerialRunner, search, speed_evidence
from .uncertainty import (
    JOINT_BIC_WINDOW,
    N_JOINT,
    ParameterSpread,
    UncertaintyNull,
    component_checks,
    describe_value,
    effect_components,
    joint_criterion,
    joint_effects,
    joint_fit,
    joint_margin,
    noise_scale,
    null_fit,
    null_sentence,
    null_start,
    parameter_spread,
    parameters_matter,
    spread_shares,
)

__all__ = ["diagnose", "setting_from_experiment", "comparison", "explanation", "Cancelled", "SIGNIFICANT_BIC",
           "AMBIGUOUS_BIC"]

#: explanations whose BIC differ by less than this are indistinguishable
AMBIGUOUS_BIC = 6.0
#: models listed in the report's ranking
N_RANKED = 10


def setting_from_experiment(experiment: Experiment) -> Setting:
    """Nominal plant and the controllers as the firmware ran them."""
    sil = SilController(experiment.sil.v_avg, experiment.sil.k_low, experiment.sil.k_high)
    controllers: dict[str, Any] = {"sil": SilOnly(sil)}
    if experiment.matching is not None:
        m = experiment.matching
        ref = solve_reference(experiment.plant, dict(m.changed), list(m.dependent), m.solve_at)
        controllers["mm"] = ModelMatching(experiment.plant, ref, sil)
    return Setting(experiment.plant, controllers, float(experiment.sample_rate_hz))


def explanation(setting: Setting, fit: FitResult, nominal: FitResult) -> str:
    """One sentence a lab member can read: the model's effects and how the errors change."""
    parts = [comp.make(values).sentence(setting.nominal)
             for comp, values in zip(fit.hypothesis.components, fit.hypothesis.split(fit.x))]
    before, after = nominal.errors, fit.errors
    change = ", ".join(f"{k.replace('_', ' ')} {before[k]:.2f} -> {after[k]:.2f}" for k in sorted(after) if k in before)
    flags = ""
    for comp, values in zip(fit.hypothesis.components, fit.hypothesis.split(fit.x)):
        z = sigmas_from_stated(setting.nominal, comp.keys[0], float(values[0])) if comp.effect == "parameter_error" else None
        if z is not None and abs(z) > IMPLAUSIBLE_SIGMAS:
            name = comp.keys[0]
            flags += (f" {name} = {float(values[0]):.4g} is {abs(z):.1f} sigma from its stated "
                      f"{setting.nominal[name]:.4g}: implausible against the measured value: re-measure {name}.")
    return f"The recordings fit best with {' and '.join(parts)} ({change}).{flags}"


def comparison(obs: Observations, nominal: Prediction, best: Prediction) -> dict[str, list[dict[str, Any]]]:
    """Measured values beside the nominal and the best model's like-for-like predictions.

    Per controller and speed (weave: sigma, omega in 1/s) and per controller, speed and frequency
    (Bode: gains in dB, phases in deg as circular means): the mean of the trials, their scatter (standard deviation; the pooled
    scatter where one trial) and the mean prediction of each model. This is what the diagnosis
    page draws to show the fit improve.
    """
    def mean(a: Any) -> float:
        return float(np.mean(a))

    weave: list[dict[str, Any]] = []
    groups: dict[tuple[str, float], list[int]] = {}
    for i, o in enumerate(obs.weave):
        groups.setdefault((o.controller, o.speed), []).append(i)
    for (ctl, v), idx in sorted(groups.items()):
        sig = np.array([obs.weave[i].sigma for i in idx])
        om = np.array([obs.weave[i].omega for i in idx])
        weave.append({"controller": ctl, "speed_mps": float(v), "n": len(idx),
                      "sigma": mean(sig), "omega": mean(om),
                      "sigma_std": float(np.std(sig, ddof=1)) if len(idx) > 1 else obs.scatter["sigma"],
                      "omega_std": float(np.std(om, ddof=1)) if len(idx) > 1 else obs.scatter["omega"],
                      "nominal": {"sigma": mean(nominal.sigma[idx]), "omega": mean(nominal.omega[idx])},
                      "best": {"sigma": mean(best.sigma[idx]), "omega": mean(best.omega[idx])}})
    bode: list[dict[str, Any]] = []
    bgroups: dict[tuple[str, float, float], list[int]] = {}
    for i, o in enumerate(obs.bode):
        bgroups.setdefault((o.controller, o.speed, round(o.frequency_hz, 3)), []).append(i)
    def angle(a: Any) -> float | None:  # circular mean, deg (None: not measured or not predicted)
        a = np.asarray(a, dtype=float)
        return float(np.degrees(np.angle(np.mean(np.exp(1j * np.radians(a)))))) if a.size and np.all(np.isfinite(a)) else None

    def phases(pred: Prediction, idx: list[int]) -> dict[str, float | None]:
        has = pred.lean_rate_deg.size == len(obs.bode)
        return {"lean_rate_deg": angle(pred.lean_rate_deg[idx]) if has else None,
                "fork_angle_deg": angle(pred.fork_angle_deg[idx]) if has else None}

    for (ctl, v, f), idx in sorted(bgroups.items()):
        bode.append({"controller": ctl, "speed_mps": float(v), "frequency_hz": float(f), "n": len(idx),
                     "lean_rate_db": mean([obs.bode[i].lean_rate_db for i in idx]),
                     "fork_angle_db": mean([obs.bode[i].fork_angle_db for i in idx]),
                     "lean_rate_deg": angle([obs.bode[i].lean_rate_deg for i in idx]),
                     "fork_angle_deg": angle([obs.bode[i].fork_angle_deg for i in idx]),
                     "scatter_db": obs.scatter["bode_db"], "scatter_deg": obs.phase_scatter,
                     "nominal": {"lean_rate_db": mean(nominal.lean_rate_db[idx]), "fork_angle_db": mean(nominal.fork_angle_db[idx]),
                                 **phases(nominal, idx)},
                     "best": {"lean_rate_db": mean(best.lean_rate_db[idx]), "fork_angle_db": mean(best.fork_angle_db[idx]),
                              **phases(best, idx)}})
    return {"weave": weave, "bode": bode}


def _separating_measurement(setting: Setting, a: FitResult, b: FitResult, obs: Observations) -> str:
    """The trial that would tell two hypotheses apart best (largest standardised difference)."""
    best = (0.0, "")
    for ctl in setting.controllers:
        for v in (1.5, 2.0, 3.0, 4.0, 5.0, 6.0):
            la = sampled_loop(setting.nominal, setting.controllers[ctl], v, a.hypothesis.model(a.x).perturbation,
                              motor_scope=a.hypothesis.model(a.x).motor_scope, fork_rate=setting.fork_rate)
            lb = sampled_loop(setting.nominal, setting.controllers[ctl], v, b.hypothesis.model(b.x).perturbation,
                              motor_scope=b.hypothesis.model(b.x).motor_scope, fork_rate=setting.fork_rate)
            wa, wb = discrete_weave(la, complex(-2, 8)), discrete_weave(lb, complex(-2, 8))
            d = abs(wa - wb) / obs.scatter["omega"]
            if d > best[0]:
                best = (d, f"impulse trials at {v:g} m/s with {'matching on' if ctl == 'mm' else 'matching off'} "
                           f"(predicted weave {wa.real:.2f}{wa.imag:+.2f}i vs {wb.real:.2f}{wb.imag:+.2f}i)")
            freqs = np.array([1.0, 1.5, 2.0, 2.5, 3.0])
            ga, gb = discrete_bode(la, freqs)[0], discrete_bode(lb, freqs)[0]
            diff = np.abs(ga - gb) / obs.scatter["bode_db"]
            i, j = np.unravel_index(np.argmax(diff), diff.shape)
            if diff[i, j] > best[0]:
                out = "lean-rate" if i == 0 else "fork-angle"
                best = (float(diff[i, j]), f"sine trials at {v:g} m/s and {freqs[j]:g} Hz with "
                        f"{'matching on' if ctl == 'mm' else 'matching off'} ({out} gains {ga[i, j]:.1f} vs {gb[i, j]:.1f} dB)")
    return best[1]


def _alternative(winner: FitResult, others: Sequence[FitResult]) -> FitResult | None:
    """The best hypothesis that explains the data another way: without the winner's main effect."""
    main = winner.hypothesis.components[0].label if winner.hypothesis.components else ""
    for f in others:
        if main not in {c.label for c in f.hypothesis.components}:
            return f
    return None


def _only_plausible_parameter_errors(checks: Sequence[dict[str, Any]], winner: FitResult) -> bool:
    """Whether the winner is made of parameter errors only, each within its stated uncertainty."""
    comps = winner.hypothesis.components
    by_label = {c["label"]: c for c in checks}
    return bool(comps) and all(c.effect == "parameter_error" and "sigmas" in by_label.get(c.label, {})
                               and by_label[c.label]["within_parameter_uncertainty"] for c in comps)


def _within_uncertainty(winner: FitResult, null: UncertaintyNull, checks: Sequence[dict[str, Any]]) -> bool:
    """Whether the plant's stated parameter uncertainty accounts for the mismatch.

    Yes when the winner is parameter errors only, each within its stated uncertainty; or when
    the null (every uncertain parameter fitted under its prior) explains the recordings better
    than the winner by strong evidence (:data:`SIGNIFICANT_BIC`). No when the winner beats the
    null by that much. In between (the two explain the recordings about equally) the winner's
    components decide: it is beyond the uncertainty when one of its effects does something the
    parameters could not (its signature leaves at least
    :data:`~refbike.diagnosis.uncertainty.WITHIN_CRITERION` beyond the parameter spread).
    """
    if _only_plausible_parameter_errors(checks, winner):
        return True
    margin = null.criterion - winner.bic  # > 0: the winner explains more
    if margin >= SIGNIFICANT_BIC:
        return False
    if margin <= -SIGNIFICANT_BIC:
        return True
    return not any("beyond_spread" in c and not c["within_parameter_uncertainty"] for c in checks)


def _joint_candidates(winner: FitResult, fits: Sequence[FitResult],
                      spread: ParameterSpread) -> list[tuple[Any, ...]]:
    """The effect sets worth refitting with the uncertain parameters beside them, each with its
    start values (a search fit's).

    The winner's effect set (:func:`~refbike.diagnosis.uncertainty.effect_components`), then the
    best single effects of the search's fits (by BIC, within
    :data:`~refbike.diagnosis.uncertainty.JOINT_BIC_WINDOW` of the best of them), up to
    :data:`~refbike.diagnosis.uncertainty.N_JOINT` in all: with the parameters held at their
    stated values, the search may need several effects (or another effect) for what one effect
    does on a bicycle whose parameters are off within their uncertainty.
    """
    out: list[tuple[Any, ...]] = []
    seen: set[tuple[str, ...]] = set()

    def add(f: FitResult) -> None:
        effects = effect_components(f.hypothesis, spread)
        key = tuple(sorted(c.label for c in effects))
        if effects and key not in seen and f.feasible:
            seen.add(key)
            pairs = list(zip(f.hypothesis.components, f.hypothesis.split(f.x)))
            x = np.concatenate([np.asarray(v, dtype=float) for c, v in pairs if c in effects])
            own = {c.keys[0]: float(v[0]) for c, v in pairs if c not in effects}
            out.append((effects, x, own, f.extra.get("bias")))

    add(winner)
    singles = sorted((f for f in fits if f.feasible and len(effect_components(f.hypothesis, spread)) == 1),
                     key=lambda f: f.bic)
    for f in singles:
        if len(out) >= N_JOINT or f.bic > singles[0].bic + JOINT_BIC_WINDOW:
            break
        add(f)
    return out


def _margin(f: FitResult) -> float:
    """A joint fit's margin over the null (:func:`~refbike.diagnosis.uncertainty.joint_margin`)."""
    return float(f.extra["margin"])


def _joint_winner(winner: FitResult, null: UncertaintyNull, joint: Sequence[FitResult]) -> FitResult | None:
    """The joint fit (effects with the uncertain parameters beside them) that explains the
    recordings beyond the plant's stated uncertainty, or None.

    The best joint fit counts when its margin over the null (tempered by the noise scale) is at
    least :data:`SIGNIFICANT_BIC` and, should the search's winner be parameter errors only, its
    criterion also beats that winner's BIC."""
    if not joint:
        return None
    best = max(joint, key=_margin)
    if _margin(best) < SIGNIFICANT_BIC:
        return None
    if not any(c.effect != "parameter_error" for c in winner.hypothesis.components) and joint_criterion(best) >= winner.bic:
        return None
    return best


def _joint_runner_up(best: FitResult, joint: Sequence[FitResult]) -> FitResult | None:
    """The best other joint fit without ``best``'s main effect."""
    main = best.hypothesis.components[0].label
    others = sorted((f for f in joint if f is not best and main not in {c.label for c in f.hypothesis.components}),
                    key=_margin, reverse=True)
    return others[0] if others else None


def _margins(runner: FitRunner, nominal: FitResult, spread: ParameterSpread, use_speed: bool, null: UncertaintyNull,
             joint: Sequence[FitResult]) -> UncertaintyNull:
    """Each joint fit's margin over the null (``extra["margin"]``); the null returned.

    When the best joint fit beats the null by strong evidence, the null is refitted once from
    that fit's parameter values (its effects left out): the joint fit's extra freedom can find
    parameter values the null's own fit missed, and that gain is not the effects' doing. The
    better null is kept.
    """
    def mark(null: UncertaintyNull) -> None:
        s2 = noise_scale([null.fit, *joint], spread)
        for f in joint:
            f.extra["margin"] = joint_margin(null, f, s2)

    mark(null)
    if not joint:
        return null
    best = max(joint, key=_margin)
    if _margin(best) >= SIGNIFICANT_BIC:
        x0 = best.x[joint_effects(best).n_parameters:]
        alt, = runner.map(null_fit, [(nominal, spread, use_speed, np.asarray(x0, dtype=float), best.extra.get("bias"))],
                          ["refitting the plant's parameters within their uncertainty from the best joint fit"], (0.99, 0.99))
        if alt.criterion < null.criterion:
            null = alt
            mark(null)
    return null


def _verdict(winner: FitResult, runner_up: FitResult | None, nominal: FitResult, mismatch: list[dict[str, Any]],
             null: UncertaintyNull | None = None, checks: Sequence[dict[str, Any]] = (),
             joint: Sequence[FitResult] | None = None) -> str:
    if winner.bic - nominal.bic > -SIGNIFICANT_BIC and not any(abs(m["z"]) >= 4 for m in mismatch):
        return "no_significant_mismatch"
    if null is not None and joint is not None:
        # the effects were refitted with the uncertain parameters beside them: they decide
        best = _joint_winner(winner, null, joint)
        if best is None:
            if joint and any(c.effect != "parameter_error" for c in winner.hypothesis.components):
                return "within_parameter_uncertainty"
        else:
            other = _joint_runner_up(best, joint)
            return "ambiguous" if other is not None and _margin(best) - _margin(other) < AMBIGUOUS_BIC else "explained"
    if null is not None and _within_uncertainty(winner, null, checks):
        return "within_parameter_uncertainty"
    if runner_up is not None and runner_up.bic - winner.bic < AMBIGUOUS_BIC:
        return "ambiguous"
    return "explained"


def _effects(setting: Setting, f: FitResult) -> list[dict[str, Any]]:
    """The contract's effects list; a parameter error of a parameter with a stated uncertainty
    also says how many sigmas (signed) its value lies from the stated one."""
    out = f.effects()
    for e in out:
        if e["effect"] == "parameter_error":
            (name, value), = e["parameters"].items()
            z = sigmas_from_stated(setting.nominal, name, value)
            if z is not None:
                e["sigmas"] = float(z)
                e["implausible"] = bool(abs(z) > IMPLAUSIBLE_SIGMAS)
    return out


def _entry(setting: Setting, f: FitResult, nominal: FitResult) -> dict[str, Any]:
    return {"effects": _effects(setting, f), "error_before": float(np.mean(list(nominal.errors.values()))),
            "error_after": float(np.mean(list(f.errors.values()))), "delta_bic": float(f.bic - nominal.bic),
            "errors": f.errors, "explanation": explanation(setting, f, nominal), "label": f.hypothesis.label}


def _joint_entry(setting: Setting, f: FitResult, nominal: FitResult) -> dict[str, Any]:
    """A ranking entry of a joint fit: its effects (sized net of the parameter spread) as the
    contract's list, the uncertain parameters fitted beside them apart (``parameters_within_uncertainty``:
    value and signed sigmas), ``delta_bic`` its criterion against the nominal model's BIC."""
    effects = joint_effects(f)
    n, k = len(effects.components), effects.n_parameters
    comps = f.hypothesis.components
    bare = FitResult(effects, f.x[:k], f.ci95[:k], f.chi2, joint_criterion(f), f.errors, f.prediction, f.feasible, f.n_obs)
    values = {c.keys[0]: float(v) for c, v in zip(comps[n:], f.x[k:])}
    sigmas = {name: float(sigmas_from_stated(setting.nominal, name, v) or 0.0) for name, v in values.items()}
    moved = sorted(sigmas, key=lambda name: -abs(sigmas[name]))[:3]
    parts = [c.make(v).sentence(setting.nominal) for c, v in zip(effects.components, effects.split(bare.x))]
    before, after = nominal.errors, f.errors
    change = ", ".join(f"{key.replace('_', ' ')} {before[key]:.2f} -> {after[key]:.2f}" for key in sorted(after) if key in before)
    spread = "; ".join(describe_value(setting.nominal, name, values[name]) for name in moved)
    text = (f"The recordings fit best with {' and '.join(parts)} on a bicycle whose parameters are fitted within their "
            f"stated uncertainty beside it (furthest moved: {spread}) ({change}).")
    return {"effects": _effects(setting, bare), "error_before": float(np.mean(list(nominal.errors.values()))),
            "error_after": float(np.mean(list(f.errors.values()))), "delta_bic": float(joint_criterion(f) - nominal.bic),
            "errors": f.errors, "explanation": text, "label": f"{effects.label} (parameters within their uncertainty)",
            "parameters_within_uncertainty": {name: {"value": values[name], "sigmas": sigmas[name]} for name in values}}


def _uncertainty_block(setting: Setting, spread: ParameterSpread, null: UncertaintyNull, checks: list[dict[str, Any]],
                       winner: FitResult, nominal: FitResult, verdict: str) -> dict[str, Any]:
    """The report's ``parameter_uncertainty`` block (see the module docstring)."""
    plant = setting.nominal
    shares = spread_shares(spread)
    sentence, named = null_sentence(plant, null, shares, nominal)
    within = [c["label"] for c in checks if c["within_parameter_uncertainty"]]
    beyond = [c["label"] for c in checks if not c["within_parameter_uncertainty"]]
    top = next(iter(shares))
    if verdict != "within_parameter_uncertainty":
        parts = []
        if within:
            parts.append(f"within the plant's stated parameter uncertainty (its parameters could do what they do): "
                         f"{', '.join(within)}")
        if beyond:
            parts.append(f"beyond it: {', '.join(beyond)}")
        sentence = ("Of the best model's components, " + "; ".join(parts) + ".") if parts else ""
        if within:
            sentence += (f" Re-measuring {top} would shrink the predicted spread most "
                         f"(it carries {shares[top]:.0%} of it).")
    return {
        "parameters": {n: {"value": plant[n], "sigma": list(stated_sigma(plant, n) or (0.0, 0.0)),
                           "spread_share": shares[n]} for n in spread.names},
        "null": {"delta_bic": float(null.criterion - nominal.bic), "values": null.values, "sigmas": null.sigmas,
                 "errors": null.fit.errors, "feasible": bool(null.fit.feasible), "named": named},
        "winner_vs_null_delta_bic": float(winner.bic - null.criterion),
        "occam": spread.occam(),
        "components": checks,
        "re_measure": top,
        "sentence": sentence.strip(),
    }


def _nominal_fit(runner: FitRunner, setting: Setting, obs: Observations, use_speed: bool) -> FitResult:
    """The nominal model, like for like from the start: the weave estimator's bias under it."""
    runner.step(0.05, "passing the nominal model through the weave estimator")
    bias0 = estimator_bias(setting, Model(), obs)
    nominal = fit_hypothesis(setting, obs, Hypothesis(()), bias=bias0, use_speed=use_speed)
    nominal.extra["bias"] = bias0
    return nominal


def _observations(experiment: Experiment, analysis: ExperimentAnalysis | None) -> Observations:
    obs = collect_observations(experiment, analysis)
    if not obs.weave and not obs.bode:
        raise ValueError(f"{experiment.path.name}: no usable weave or Bode observation in the trials")
    return obs


def diagnose(experiment: Experiment, analysis: ExperimentAnalysis | None = None, *, progress: Progress | None = None,
             cancelled: Callable[[], bool] | None = None, parameters: Sequence[str] | None = None,
             client: Any = None) -> dict[str, Any]:
    """Diagnose an experiment: the contract's report (section 4) plus details.

    Parameters
    ----------
    experiment : Experiment
    analysis : ExperimentAnalysis, optional
        Default: analyse the trials (manifest windows where given, else automatic).
    progress : callable(fraction, message), optional
    cancelled : callable() -> bool, optional
        Checked between fits; the diagnosis raises :class:`Cancelled` when it returns True.
    parameters : sequence of str, optional
        Parameters offered as parameter errors (default: all of the linear model).
    client : distributed.Client, optional
        Run each stage's independent fits as tasks on this Dask cluster (same report);
        default: all in this process.
    """
    def step(fraction: float, message: str) -> None:
        if cancelled is not None and cancelled():
            raise Cancelled("diagnosis cancelled")
        if progress is not None:
            progress(fraction, message)

    step(0.0, "analysing trials")
    obs = _observations(experiment, analysis)
    setting = setting_from_experiment(experiment)
    if client is None:
        runner: FitRunner = SerialRunner(setting, obs, progress, cancelled)
    else:
        runner = DaskRunner(client, setting, obs, progress, cancelled)
    try:
        return _diagnose(runner, setting, obs, experiment, parameters)
    finally:
        close = getattr(runner, "close", None)
        if close is not None:
            close()


def _diagnose(runner: FitRunner, setting: Setting, obs: Observations, experiment: Experiment,
              parameters: Sequence[str] | None) -> dict[str, Any]:
    use_speed = speed_evidence(obs)
    nominal = _nominal_fit(runner, setting, obs, use_speed)
    spread = parameter_spread(setting, obs, nominal, use_speed)
    mismatch = localise(obs, nominal.prediction, spread=spread.columns if spread is not None else ())
    # the null's fit (the longest single task) starts as soon as the pairs are fitted and runs
    # beside the growth, the leaders, the refits without each component and the held-out refits;
    # a later stage can change its start (a parameter-only fit with a lower criterion), and then
    # it is submitted again from the new start, so the null is always the one from the start
    # the finished search gives
    costs: dict[bytes, float] = {}
    null_task: list[tuple[NDArray[np.float64], Pending]] = []

    def submit_null(fits: Sequence[FitResult]) -> None:
        if spread is None:
            return
        x0 = null_start(setting, obs, nominal, spread, use_speed, fits, costs)
        if null_task and np.array_equal(null_task[0][0], x0):
            return
        if null_task:
            null_task.pop()[1].cancel()
        null_task.append((x0, runner.submit(null_fit, (nominal, spread, use_speed, x0))))

    found = search(runner, setting, obs, single_components(experiment.plant, parameters), nominal.extra["bias"], use_speed,
                   on_fits=submit_null)
    winner = found.leaders[0]
    null = checks = None
    if spread is not None:
        runner.step(0.93, "fitting the plant's parameters within their stated uncertainty")
        submit_null(found.ranked)
        checks = component_checks(setting, obs, winner, spread, use_speed)
    runner.step(0.95, "checking the winner on held-out trials")
    checked = held_out(runner, setting, obs, winner, nominal, use_speed)
    if null_task:
        null = null_task[0][1].result()
    joint: list[FitResult] | None = None
    if spread is not None and null is not None:
        # the candidate effects refitted with the uncertain parameters beside them, so their
        # sizes are net of the parameter spread and they are tested against the null directly
        matter = parameters_matter(spread, residuals(obs, winner.prediction, use_speed), winner.hypothesis.n_parameters)
        todo = _joint_candidates(winner, found.ranked, spread) if matter else []
        joint = runner.map(joint_fit, [(spread, use_speed, *candidate[:2], null, *candidate[2:]) for candidate in todo],
                           [f"refitting {Hypothesis(candidate[0]).label} with the plant's parameters within their "
                            f"uncertainty" for candidate in todo], (0.97, 0.99))
        joint = [f for f in joint if f.feasible]
        null = _margins(runner, nominal, spread, use_speed, null, joint)
    runner_up = _alternative(winner, found.leaders[1:])
    verdict = _verdict(winner, runner_up, nominal, mismatch, null, checks or (), joint)
    best_joint = _joint_winner(winner, null, joint) if null is not None and joint else None
    if verdict not in ("explained", "ambiguous"):
        best_joint = None
    ranking = [_entry(setting, f, nominal) for f in found.ranked[:N_RANKED]]
    best = winner
    if best_joint is not None and joint is not None:
        ranking = [_joint_entry(setting, f, nominal) for f in sorted(joint, key=_margin, reverse=True)
                   if _margin(f) >= _margin(best_joint) - SIGNIFICANT_BIC] + ranking
        best = best_joint
    # the pair the separating measurement is for, and the runner-up's label
    first, second = winner, runner_up
    second_label = runner_up.hypothesis.label if runner_up is not None else ""
    if best_joint is not None and joint is not None and verdict == "ambiguous":
        first, second = best_joint, _joint_runner_up(best_joint, joint)
        if second is not None:
            second_label = joint_effects(second).label
    report: dict[str, Any] = {
        "verdict": verdict,
        "mismatch": mismatch,
        "ranking": ranking[:N_RANKED],
        "fit": {"nominal": nominal.errors, "best": best.errors},
        "held_out": checked,
        "comparison": comparison(obs, nominal.prediction, best.prediction),
        "observations": {"weave": len(obs.weave), "bode": len(obs.bode), "rejected_windows": obs.rejected,
                         "scatter": obs.scatter, "speed_evidence": use_speed},
    }
    if spread is not None and null is not None:
        report["parameter_uncertainty"] = _uncertainty_block(setting, spread, null, checks or [], winner, nominal, verdict)
        report["parameter_uncertainty"]["joint"] = [
            {"label": joint_effects(f).label,
             "delta_bic_vs_null": float(joint_criterion(f) - null.criterion), "margin": _margin(f)}
            for f in sorted(joint or [], key=_margin, reverse=True)]
        if verdict == "within_parameter_uncertainty":
            report["ranking"][0]["explanation"] += " " + report["parameter_uncertainty"]["sentence"]
    if verdict == "ambiguous":
        assert second is not None
        report["separating_measurement"] = _separating_measurement(setting, first, second, obs)
        report["ranking"][0]["explanation"] += (f" {second_label} explains the data about as well; "
                                                f"{report['separating_measurement']} would tell them apart.")
    runner.step(1.0, "done")
    return report
