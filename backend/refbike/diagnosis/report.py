"""The diagnosis: locate the mismatch, search explanations, rank them, check the winner, report.

:func:`diagnose` returns the report of ``shared/spec/contracts.md`` section 4. The search fits
every single effect (parameter errors screened by a linearised step first), then all pairs of the
best singles, then grows the best pair greedily while the BIC keeps falling by more than
:data:`SIGNIFICANT_BIC`. The best few are refitted with the estimator's own bias (predictions
through the same weave fit as the recordings). The winner is checked on held-out data: refitted
without the Bode trials it must still predict them better than the nominal model.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Sequence

import numpy as np

from refbike.dynamics.controllers import ModelMatching, SilController, SilOnly
from refbike.dynamics.matching import solve_reference
from refbike.trials.analysis import ExperimentAnalysis
from refbike.trials.manifest import Experiment

from .discrete import discrete_bode, discrete_weave, sampled_loop
from .fitting import Component, FitResult, Hypothesis, fit_hypothesis, residuals, single_components
from .localise import localise
from .observations import Observations, collect_observations
from .predict import Model, Prediction, Setting, error_measures, estimator_bias, predict

__all__ = ["diagnose", "setting_from_experiment", "SIGNIFICANT_BIC", "AMBIGUOUS_BIC"]

#: a model must lower the BIC by this much to count as an explanation (strong evidence)
SIGNIFICANT_BIC = 10.0
#: explanations whose BIC differ by less than this are indistinguishable
AMBIGUOUS_BIC = 6.0
N_BEST_SINGLES = 6
N_PARAMETER_FITS = 6
#: the largest model the search builds
MAX_COMPONENTS = 5

Progress = Callable[[float, str], None]


class Cancelled(Exception):
    """The caller asked the diagnosis to stop."""


def setting_from_experiment(experiment: Experiment) -> Setting:
    """Nominal plant and the controllers as the firmware ran them."""
    sil = SilController(experiment.sil.v_avg, experiment.sil.k_low, experiment.sil.k_high)
    controllers: dict[str, Any] = {"sil": SilOnly(sil)}
    if experiment.matching is not None:
        m = experiment.matching
        ref = solve_reference(experiment.plant, dict(m.changed), list(m.dependent), m.solve_at)
        controllers["mm"] = ModelMatching(experiment.plant, ref, sil)
    return Setting(experiment.plant, controllers, float(experiment.sample_rate_hz))


def _speed_evidence(obs: Observations) -> bool:
    """Whether the logged sensor speed differs measurably from the treadmill speed."""
    if obs.speed_true.size < 3:
        return False
    diff = obs.speed_logged - obs.speed_true
    se = obs.scatter["speed"] / math.sqrt(diff.size)
    return bool(abs(diff.mean()) > max(5 * se, 0.02) or np.std(diff) > 3 * obs.scatter["speed"] and abs(np.polyfit(obs.speed_true, diff, 1)[0]) > 0.01)


def _screen_parameters(setting: Setting, obs: Observations, comps: list[Component], use_speed: bool,
                       bias: np.ndarray, base: FitResult | None = None, keep: int = N_PARAMETER_FITS) -> list[Component]:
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
        step = -float(j @ r0) / max(float(j @ j), 1e-300)
        step = float(np.clip(x0[0] + step, comp.lower[0], comp.upper[0]) - x0[0])
        gain = float(r0 @ r0 - np.sum((r0 + j * step) ** 2))
        scored.append((gain, comp))
    scored.sort(key=lambda s: -s[0])
    return [c for _, c in scored[:keep]]


#: like-for-like rounds: refit with the estimator bias of the last fit while the parameters still
#: move by more than this share of their 95 % half-width, at most MAX_BIAS_ROUNDS times
BIAS_SETTLED = 0.2
MAX_BIAS_ROUNDS = 3


def _fit_l4l(setting: Setting, obs: Observations, hyp: Hypothesis, bias: np.ndarray, use_speed: bool,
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


def _explain(fit: FitResult, nominal: FitResult) -> str:
    parts = []
    for e in fit.effects():
        p = e["parameters"]
        name = e["effect"]
        if name == "steer_viscous_friction":
            parts.append(f"viscous steer friction of {p['c']:.3g} N m s/rad")
        elif name == "steer_coulomb_friction":
            parts.append(f"Coulomb steer friction of {p['tau']:.3g} N m")
        elif name == "motor_torque_gain":
            what = "the commanded fork torque" if e.get("scope", "all") == "all" else "the fork torque beyond the SIL part"
            parts.append(f"a fork motor that applies {p['k']:.3g} x {what}")
        elif name == "fork_encoder_scale":
            parts.append(f"a fork encoder that reads {p['s']:.3g} x the true angle")
        elif name == "lean_rate_gyro_scale":
            parts.append(f"a lean-rate gyro that reads {p['s']:.3g} x the true rate")
        elif name == "speed_sensor_calibration":
            parts.append(f"a speed sensor reading {p['slope']:.4g} v {p['offset']:+.3g} m/s, so the gains are scheduled on the wrong speed")
        elif name == "control_delay":
            parts.append(f"a control delay of {1000 * p['tau']:.3g} ms")
        elif name == "tire_lateral_slip":
            parts.append(f"tyres that slip sideways (relaxation length {p['relaxation_length']:.3g} m, cornering "
                         f"stiffness {p['cornering_stiffness']:.3g} per rad of slip, i.e. {p['cornering_stiffness'] * math.pi / 180:.3g} per degree)")
        elif name == "parameter_error":
            (k, v), = p.items()
            parts.append(f"{k} = {v:.4g} instead of {nominal.extra['nominal_values'][k]:.4g}")
    before, after = nominal.errors, fit.errors
    change = ", ".join(f"{k.replace('_', ' ')} {before[k]:.2f} -> {after[k]:.2f}" for k in sorted(after) if k in before)
    return f"The recordings fit best with {' and '.join(parts)} ({change})."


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


def _without_each(setting: Setting, obs: Observations, best: FitResult, use_speed: bool) -> list[FitResult]:
    """The winner refitted without each of its components in turn, from its own solution.

    The sub-models met during the search were fitted from other starts (and a growth step's
    gain can come from re-optimising the other components rather than from the new one, which
    then sits at its neutral value): warm-started, they show what each component really adds.
    """
    comps = best.hypothesis.components
    if len(comps) < 2:
        return []
    parts = best.hypothesis.split(best.x)
    out = []
    for j in range(len(comps)):
        sub = Hypothesis(comps[:j] + comps[j + 1:])
        start = np.concatenate([np.asarray(p, dtype=float) for i, p in enumerate(parts) if i != j])
        fit = fit_hypothesis(setting, obs, sub, bias=best.extra.get("bias"), use_speed=use_speed, start=start)
        if fit.feasible:
            out.append(fit)
    return out


def _parsimonious(best: FitResult, fits: Sequence[FitResult]) -> FitResult:
    """The smallest sub-model of ``best`` that is not significantly worse (backward elimination)."""
    mine = {c.label for c in best.hypothesis.components}
    subs = [f for f in fits if {c.label for c in f.hypothesis.components} < mine
            and f.bic < best.bic + SIGNIFICANT_BIC]
    if not subs:
        return best
    return min(subs, key=lambda f: (len(f.hypothesis.components), f.bic))


def _subset(obs: Observations, weave: bool = True, bode: bool = True) -> Observations:
    return dataclasses.replace(obs, weave=obs.weave if weave else (), bode=obs.bode if bode else ())


def _held_out(setting: Setting, obs: Observations, fit: FitResult, nominal: FitResult, use_speed: bool) -> dict[str, Any]:
    """Check the winner on conditions it was not fitted to; compare with the nominal model.

    Three checks: refit without the Bode trials and predict them (``held_out`` = "bode trials";
    a parameter that only the Bode trials determine, such as an encoder scale, is then free and
    this check says little about it), refit without each impulse speed in turn and predict
    that speed's weave (``each_speed``), and refit without each band of Bode frequencies in turn
    and predict that band's gains (``each_frequency_band``).
    """
    k = fit.hypothesis.n_parameters
    if not k or not (obs.weave or obs.bode):
        return {}
    out: dict[str, Any] = {}
    model = fit.hypothesis.model(fit.x)
    full_bias = estimator_bias(setting, model, obs)
    nw = len(obs.weave)
    if obs.bode and obs.weave:
        train = _subset(obs, bode=False)
        refit = fit_hypothesis(setting, train, fit.hypothesis, bias=full_bias[:nw], use_speed=use_speed, start=fit.x)
        refit_model = refit.hypothesis.model(refit.x)
        pred = predict(setting, refit_model, obs, estimator_bias(setting, refit_model, obs))
        held = {key: v for key, v in error_measures(obs, pred).items() if key.startswith("bode")}
        nominal_held = {key: v for key, v in nominal.errors.items() if key.startswith("bode")}
        out.update({"held_out": "bode trials", "refit_parameters": refit.effects(), "error_held_out": held,
                    "error_nominal": nominal_held, "improves": bool(all(held[key] < nominal_held[key] for key in held))})
    speeds = sorted({o.speed for o in obs.weave})
    if len(speeds) >= 3:
        held_err: list[float] = []
        nominal_err: list[float] = []
        for v in speeds:
            keep = [i for i, o in enumerate(obs.weave) if o.speed != v]
            test = [i for i, o in enumerate(obs.weave) if o.speed == v]
            train = dataclasses.replace(obs, weave=tuple(obs.weave[i] for i in keep))
            bias = np.concatenate([full_bias[keep], full_bias[nw:]])
            refit = fit_hypothesis(setting, train, fit.hypothesis, bias=bias, use_speed=use_speed, start=fit.x)
            pred = predict(setting, refit.hypothesis.model(refit.x), obs, full_bias)
            for i in test:
                o = obs.weave[i]
                held_err += [abs(o.sigma - pred.sigma[i]), abs(o.omega - pred.omega[i])]
                nominal_err += [abs(o.sigma - nominal.prediction.sigma[i]), abs(o.omega - nominal.prediction.omega[i])]
        out["each_speed"] = {"held_out": "each impulse speed in turn", "speeds": speeds,
                             "weave_error_held_out": float(np.mean(held_err)),
                             "weave_error_nominal": float(np.mean(nominal_err)),
                             "improves": bool(np.mean(held_err) < np.mean(nominal_err))}
    bands = _frequency_bands(obs)
    if len(bands) >= 2:
        nb = len(obs.bode)
        held_err, nominal_err = [], []
        for band in bands:
            keep = [i for i in range(nb) if i not in band]
            train = dataclasses.replace(obs, bode=tuple(obs.bode[i] for i in keep))
            bias = np.concatenate([full_bias[:nw], full_bias[nw:nw + nb][keep], full_bias[nw + nb:][keep]])
            refit = fit_hypothesis(setting, train, fit.hypothesis, bias=bias, use_speed=use_speed, start=fit.x)
            pred = predict(setting, refit.hypothesis.model(refit.x), obs, full_bias)
            for i in band:
                o = obs.bode[i]
                held_err += [abs(o.lean_rate_db - pred.lean_rate_db[i]), abs(o.fork_angle_db - pred.fork_angle_db[i])]
                nominal_err += [abs(o.lean_rate_db - nominal.prediction.lean_rate_db[i]),
                                abs(o.fork_angle_db - nominal.prediction.fork_angle_db[i])]
        edges = [[float(min(obs.bode[i].frequency_hz for i in b)), float(max(obs.bode[i].frequency_hz for i in b))] for b in bands]
        out["each_frequency_band"] = {"held_out": "each band of Bode frequencies in turn", "bands_hz": edges,
                                      "bode_error_held_out_db": float(np.mean(held_err)),
                                      "bode_error_nominal_db": float(np.mean(nominal_err)),
                                      "improves": bool(np.mean(held_err) < np.mean(nominal_err))}
    return out


#: Bode frequency bands held out in turn (at most this many; each with at least two windows)
N_FREQUENCY_BANDS = 4


def _frequency_bands(obs: Observations) -> list[list[int]]:
    """Bode observations split into contiguous frequency bands of about equal count (both
    controllers together, so a band's trials are predicted from the other frequencies)."""
    order = sorted(range(len(obs.bode)), key=lambda i: obs.bode[i].frequency_hz)
    k = min(N_FREQUENCY_BANDS, len(order) // 2)
    return [list(map(int, part)) for part in np.array_split(order, k)] if k >= 2 else []


def diagnose(experiment: Experiment, analysis: ExperimentAnalysis | None = None, *, progress: Progress | None = None,
             cancelled: Callable[[], bool] | None = None, parameters: Sequence[str] | None = None) -> dict[str, Any]:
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
    """
    def step(fraction: float, message: str) -> None:
        if cancelled is not None and cancelled():
            raise Cancelled("diagnosis cancelled")
        if progress is not None:
            progress(fraction, message)

    step(0.0, "analysing trials")
    obs = collect_observations(experiment, analysis)
    if not obs.weave and not obs.bode:
        raise ValueError(f"{experiment.path.name}: no usable weave or Bode observation in the trials")
    setting = setting_from_experiment(experiment)
    use_speed = _speed_evidence(obs)
    # like for like from the start: the weave estimator's bias under the nominal model
    step(0.05, "passing the nominal model through the weave estimator")
    bias0 = estimator_bias(setting, Model(), obs)
    nominal = fit_hypothesis(setting, obs, Hypothesis(()), bias=bias0, use_speed=use_speed)
    nominal.extra["nominal_values"] = dict(experiment.plant.values)
    mismatch = localise(obs, nominal.prediction)

    comps = single_components(experiment.plant, parameters)
    others = [c for c in comps if c.effect != "parameter_error"]
    step(0.1, "screening parameter errors")
    params = _screen_parameters(setting, obs, [c for c in comps if c.effect == "parameter_error"], use_speed, bias0)
    singles: list[FitResult] = []
    todo = others + params
    for i, comp in enumerate(todo):
        step(0.1 + 0.35 * i / len(todo), f"fitting {comp.label}")
        singles.append(_fit_l4l(setting, obs, Hypothesis((comp,)), bias0, use_speed))
    singles = [s for s in singles if s.feasible]
    singles.sort(key=lambda f: f.bic)
    top = singles[:N_BEST_SINGLES]

    fits: list[FitResult] = list(singles)
    pairs = [(a, b) for i, a in enumerate(top) for b in top[i + 1:]
             if a.hypothesis.components[0].effect != b.hypothesis.components[0].effect
             or a.hypothesis.components[0].effect == "parameter_error"]
    for i, (a, b) in enumerate(pairs):
        step(0.45 + 0.3 * i / max(len(pairs), 1), f"fitting {a.hypothesis.label} + {b.hypothesis.label}")
        hyp = Hypothesis(a.hypothesis.components + b.hypothesis.components)
        fits.append(_fit_l4l(setting, obs, hyp, a.extra["bias"], use_speed, start=np.concatenate([a.x, b.x])))
    fits = [f for f in fits if f.feasible]
    fits.sort(key=lambda f: f.bic)
    best = fits[0]
    all_params = [c for c in comps if c.effect == "parameter_error"]
    while len(best.hypothesis.components) < MAX_COMPONENTS:
        # grow: every other effect, and the parameter errors that look best given the current model
        labels = {c.label for c in best.hypothesis.components}
        effects = {c.effect for c in best.hypothesis.components if c.effect != "parameter_error"}
        bias = best.extra["bias"]
        extra = [c for c in others if c.label not in labels and c.effect not in effects]
        extra += _screen_parameters(setting, obs, [c for c in all_params if c.label not in labels], use_speed, bias,
                                    base=best, keep=4)
        trial = []
        for c in extra:
            step(0.8, f"trying {best.hypothesis.label} + {c.label}")
            trial.append(fit_hypothesis(setting, obs, Hypothesis(best.hypothesis.components + (c,)), bias=bias,
                                        use_speed=use_speed, start=np.concatenate([best.x, c.start]), max_nfev=12))
        trial = [t for t in trial if t.feasible]
        if not trial:
            break
        cand = min(trial, key=lambda f: f.bic)
        if cand.bic > best.bic - SIGNIFICANT_BIC:
            break
        cand = _fit_l4l(setting, obs, cand.hypothesis, bias, use_speed, start=cand.x)
        fits.append(cand)
        if cand.bic > best.bic - SIGNIFICANT_BIC or not cand.feasible:
            break
        best = cand
    fits.sort(key=lambda f: f.bic)

    # like for like: refit the leaders with the estimator's own bias under each of them
    step(0.85, "refitting the leaders through the weave estimator")
    nominal_b = nominal
    leaders: list[FitResult] = []
    seen: set[str] = set()
    for f in fits:
        if f.hypothesis.label in seen:
            continue
        seen.add(f.hypothesis.label)
        bias = estimator_bias(setting, f.hypothesis.model(f.x), obs, per_condition=12)
        leader = fit_hypothesis(setting, obs, f.hypothesis, bias=bias, use_speed=use_speed, start=f.x)
        leader.extra["bias"] = bias
        leaders.append(leader)
        if len(leaders) == 3:
            break
    leaders.sort(key=lambda f: f.bic)
    step(0.9, "dropping components the winner does not need")
    simplest = _parsimonious(leaders[0], leaders + fits + _without_each(setting, obs, leaders[0], use_speed))
    if simplest is not leaders[0]:
        if simplest not in leaders:
            bias = estimator_bias(setting, simplest.hypothesis.model(simplest.x), obs, per_condition=12)
            simplest = fit_hypothesis(setting, obs, simplest.hypothesis, bias=bias, use_speed=use_speed, start=simplest.x)
        leaders = [simplest] + [f for f in leaders if f.hypothesis.label != simplest.hypothesis.label]
    ranked = leaders + [f for f in fits if f.hypothesis.label not in {l.hypothesis.label for l in leaders}]

    step(0.95, "checking the winner on held-out trials")
    winner = leaders[0]
    delta = winner.bic - nominal_b.bic
    if delta > -SIGNIFICANT_BIC and not any(abs(m["z"]) >= 4 for m in mismatch):
        verdict = "no_significant_mismatch"
    else:
        verdict = "explained"
        runner = _alternative(winner, leaders[1:])
        if runner is not None and runner.bic - winner.bic < AMBIGUOUS_BIC:
            verdict = "ambiguous"

    def entry(f: FitResult, ref: FitResult) -> dict[str, Any]:
        nom = ref
        return {"effects": f.effects(), "error_before": float(np.mean(list(nom.errors.values()))),
                "error_after": float(np.mean(list(f.errors.values()))), "delta_bic": float(f.bic - nom.bic),
                "errors": f.errors, "explanation": _explain(f, nominal_b), "label": f.hypothesis.label}

    ranking = [entry(f, nominal) for f in ranked[:10]]
    report: dict[str, Any] = {
        "verdict": verdict,
        "mismatch": mismatch,
        "ranking": ranking,
        "fit": {"nominal": nominal_b.errors, "best": winner.errors},
        "held_out": _held_out(setting, obs, winner, nominal_b, use_speed),
        "comparison": comparison(obs, nominal_b.prediction, winner.prediction),
        "observations": {"weave": len(obs.weave), "bode": len(obs.bode), "rejected_windows": obs.rejected,
                         "scatter": obs.scatter, "speed_evidence": use_speed},
    }
    if verdict == "ambiguous":
        runner = _alternative(winner, leaders[1:])
        assert runner is not None
        report["separating_measurement"] = _separating_measurement(setting, winner, runner, obs)
        report["ranking"][0]["explanation"] += (f" {runner.hypothesis.label} explains the data about as well; "
                                                f"{report['separating_measurement']} would tell them apart.")
    step(1.0, "done")
    return report
