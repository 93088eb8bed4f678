"""The plant's stated parameter uncertainty in the diagnosis: prior, bounds, spread, verdict (issue 19)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from refbike.diagnosis.effects import ParameterErrorEffect
from refbike.diagnosis.fitting import Component, FitResult, Hypothesis, prior_rows, prior_terms, robust_chi2
from refbike.diagnosis.prior import BOUND_SIGMAS, sigmas_from_stated, stated_sigma, uncertain_parameters
from refbike.dynamics.parameters import ParameterSet


def _without_uncertainty(plant: ParameterSet) -> ParameterSet:
    return ParameterSet(dict(plant.values), name=plant.name)


def test_stated_uncertainty_reads_as_one_sigma_per_side(thesis_plant) -> None:
    # IBxx 1.64 [-0.64, +1.36]: 1.0 is one sigma below, 3.0 one sigma above
    assert stated_sigma(thesis_plant, "IBxx") == pytest.approx((0.64, 1.36))
    assert sigmas_from_stated(thesis_plant, "IBxx", 1.0) == pytest.approx(-1.0)
    assert sigmas_from_stated(thesis_plant, "IBxx", 3.0) == pytest.approx(1.0)
    assert sigmas_from_stated(thesis_plant, "IBxx", 1.64) == 0.0
    bare = _without_uncertainty(thesis_plant)
    assert stated_sigma(bare, "IBxx") is None and sigmas_from_stated(bare, "IBxx", 2.0) is None
    assert uncertain_parameters(bare) == []
    assert "g" not in uncertain_parameters(thesis_plant) and "IBxx" in uncertain_parameters(thesis_plant)


def test_bounds_widen_to_the_prior_but_stay_as_today_without_uncertainty(thesis_plant) -> None:
    lo, hi = ParameterErrorEffect.bounds_for(thesis_plant, "xB")
    assert (lo, hi) == pytest.approx((0.462 - BOUND_SIGMAS * 0.05, 0.462 + BOUND_SIGMAS * 0.05))
    assert hi > 0.462 + 2 * 0.05, "a value beyond 2 sigma must be reachable, or it can never be flagged"
    bare = _without_uncertainty(thesis_plant)
    assert ParameterErrorEffect.bounds_for(bare, "xB") == pytest.approx((0.7 * 0.462, 1.3 * 0.462))
    assert ParameterErrorEffect.bounds_for(bare, "zB") == pytest.approx((1.3 * -0.698, 0.7 * -0.698))


@pytest.mark.parametrize("value", [0.40, 0.462, 0.50, 0.55, 0.61])
def test_prior_row_costs_exactly_z_squared_under_the_robust_loss(thesis_plant, value: float) -> None:
    hyp = Hypothesis((Component.parameter_error(thesis_plant, "xB"),))
    terms = prior_terms(thesis_plant, hyp)
    assert terms == [(0, "xB")]
    z = (value - 0.462) / 0.05
    assert robust_chi2(prior_rows(thesis_plant, terms, [value])) == pytest.approx(z**2, rel=1e-9, abs=1e-12)
    assert prior_terms(_without_uncertainty(thesis_plant), hyp) == []


def test_localise_without_spread_is_unchanged_and_with_it_discounts(thesis_plant) -> None:
    from refbike.diagnosis.localise import localise
    from refbike.diagnosis.observations import Observations, WeaveObservation
    from refbike.diagnosis.predict import Prediction

    speeds = [2.0, 2.0, 3.0, 3.0, 4.0, 4.0]
    weave = [WeaveObservation("sil", v, -2.0, 7.0 + 0.01 * i, 100, 0.1, "f") for i, v in enumerate(speeds)]
    obs = Observations(weave=weave, bode=[], speed_true=np.array([]), speed_logged=np.array([]),
                       scatter={"sigma": 0.1, "omega": 0.1, "bode_db": 0.25, "speed": 0.01})
    n = len(weave)
    pred = Prediction(np.full(n, -2.0), np.full(n, 7.6), np.zeros(0), np.zeros(0), np.zeros(0))
    plain = localise(obs, pred)
    (stmt,) = [s for s in plain if s["observable"] == "weave_imag"]
    assert stmt["z"] == pytest.approx((np.mean([7.0, 7.01]) - 7.6) / (0.1 / math.sqrt(2)))
    assert "z_with_uncertainty" not in stmt
    # one parameter whose one sigma moves every omega by 0.5 rad/s: the 0.6 rad/s gap is ~1.2 sigma
    moved = Prediction(np.full(n, -2.0), np.full(n, 8.1), np.zeros(0), np.zeros(0), np.zeros(0))
    (with_spread,) = [s for s in localise(obs, pred, spread=[moved]) if s["observable"] == "weave_imag"]
    assert with_spread["z"] == stmt["z"]
    assert with_spread["parameter_spread"] == pytest.approx(0.5)
    assert abs(with_spread["z_with_uncertainty"]) < 1.3 < 4 < abs(stmt["z"])


def _fit(hyp: Hypothesis, bic: float, x: list[float]) -> FitResult:
    from refbike.diagnosis.predict import Prediction
    empty = Prediction(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))
    return FitResult(hyp, np.array(x), np.zeros((len(x), 2)), bic, bic, {}, empty)


def test_verdict_rules(thesis_plant) -> None:
    from refbike.diagnosis.effects import SteerViscousFriction
    from refbike.diagnosis.report import _verdict
    from refbike.diagnosis.uncertainty import UncertaintyNull

    nominal = _fit(Hypothesis(()), 1000.0, [])
    friction = _fit(Hypothesis((Component.of(SteerViscousFriction),)), 500.0, [0.3])
    mismatch = [{"z": 8.0}]
    # no stated uncertainty (no null): the contract's verdicts as before
    assert _verdict(friction, None, nominal, mismatch) == "explained"
    assert _verdict(_fit(Hypothesis(()), 995.0, []), None, nominal, []) == "no_significant_mismatch"
    null_close = UncertaintyNull(nominal, 505.0, {}, {}, {})
    null_better = UncertaintyNull(nominal, 480.0, {}, {}, {})
    null_far = UncertaintyNull(nominal, 700.0, {}, {}, {})
    mimicked = [{"label": "steer_viscous_friction", "beyond_spread": 3.0, "within_parameter_uncertainty": True}]
    distinct = [{"label": "steer_viscous_friction", "beyond_spread": 40.0, "within_parameter_uncertainty": False}]
    # the null explains about as well: the friction's signature decides
    assert _verdict(friction, None, nominal, mismatch, null_close, mimicked) == "within_parameter_uncertainty"
    assert _verdict(friction, None, nominal, mismatch, null_close, distinct) == "explained"
    # strong evidence either way decides by itself
    assert _verdict(friction, None, nominal, mismatch, null_better, distinct) == "within_parameter_uncertainty"
    assert _verdict(friction, None, nominal, mismatch, null_far, mimicked) == "explained"
    # parameter errors only, each within 2 sigma: within, however the null's criterion came out
    perr = _fit(Hypothesis((Component.parameter_error(thesis_plant, "xB"),)), 500.0, [0.5])
    checks = [{"label": "parameter_error(xB)", "sigmas": 0.76, "within_parameter_uncertainty": True}]
    assert _verdict(perr, None, nominal, mismatch, null_far, checks) == "within_parameter_uncertainty"
    checks[0].update(sigmas=2.6, within_parameter_uncertainty=False)
    assert _verdict(perr, None, nominal, mismatch, null_far, checks) == "explained"


def test_joint_fits_decide_the_verdict_by_their_margin_over_the_null(thesis_plant) -> None:
    # the effects refitted with the uncertain parameters beside them: named when one beats the
    # null by strong evidence, within the uncertainty when none does, ambiguous when two are close
    from refbike.diagnosis.effects import LeanRateGyroScale, SteerViscousFriction
    from refbike.diagnosis.report import _verdict
    from refbike.diagnosis.uncertainty import UncertaintyNull

    nominal = _fit(Hypothesis(()), 1000.0, [])
    friction = _fit(Hypothesis((Component.of(SteerViscousFriction),)), 500.0, [0.3])
    gyro = _fit(Hypothesis((Component.of(LeanRateGyroScale),)), 520.0, [0.9])
    null = UncertaintyNull(nominal, 505.0, {}, {}, {})
    mismatch = [{"z": 8.0}]
    distinct = [{"label": "steer_viscous_friction", "beyond_spread": 40.0, "within_parameter_uncertainty": False}]
    assert _verdict(friction, None, nominal, mismatch, null, distinct) == "explained"  # the search's judgement
    friction.extra["margin"], gyro.extra["margin"] = 4.0, -3.0
    assert _verdict(friction, None, nominal, mismatch, null, distinct, [friction, gyro]) == "within_parameter_uncertainty"
    friction.extra["margin"] = 25.0
    assert _verdict(friction, None, nominal, mismatch, null, distinct, [friction, gyro]) == "explained"
    gyro.extra["margin"] = 22.0
    assert _verdict(friction, None, nominal, mismatch, null, distinct, [friction, gyro]) == "ambiguous"
    # no joint fit made (the parameters do not matter to the winner): the search's judgement
    assert _verdict(friction, None, nominal, mismatch, null, distinct, []) == "explained"


def test_noise_scale_margin_and_parameters_matter() -> None:
    from refbike.diagnosis.uncertainty import (
        NOISE_FLOOR,
        ParameterSpread,
        UncertaintyNull,
        joint_margin,
        noise_scale,
        parameters_matter,
    )

    rng = np.random.default_rng(0)
    n, m = 60, 3
    spread = ParameterSpread(("a", "b", "c"), np.ones(m), 10.0 * rng.standard_normal((n, m)))
    assert 2.9 < spread.effective_parameters() <= 3.0  # each parameter pinned down by the data
    null_fit = _fit(Hypothesis(()), 0.0, [])
    null_fit = dataclasses.replace(null_fit, chi2=30.0, prior=2.0, n_obs=n)
    joint = dataclasses.replace(_fit(Hypothesis(()), 0.0, []), chi2=11.4, prior=1.0, n_obs=n, extra={"k_effects": 1})
    s2 = noise_scale([null_fit, joint], spread)
    assert s2 == pytest.approx(11.4 / (n - spread.effective_parameters() - 1))
    null = UncertaintyNull(null_fit, 32.0, {}, {}, {})
    assert joint_margin(null, joint, s2) == pytest.approx((30.0 - 11.4) / s2 + 1.0 - np.log(n))
    assert joint_margin(null, joint, 1.0) < joint_margin(null, joint, s2)  # tempering sharpens, never blunts
    floor = dataclasses.replace(joint, chi2=0.0)
    assert noise_scale([floor], spread) == NOISE_FLOOR
    # residuals the parameters explain (within their spread) versus noise alone
    r_noise = 0.4 * rng.standard_normal(n)
    r_param = r_noise + spread.J @ np.array([0.05, -0.03, 0.02])
    assert not parameters_matter(spread, r_noise, 1)
    assert parameters_matter(spread, r_param, 1)


def test_explanation_flags_an_implausible_parameter(thesis_plant) -> None:
    from refbike.diagnosis.predict import Setting
    from refbike.diagnosis.report import explanation

    setting = Setting(thesis_plant, {})
    nominal = _fit(Hypothesis(()), 1000.0, [])
    far = _fit(Hypothesis((Component.parameter_error(thesis_plant, "xB"),)), 500.0, [0.59])
    near = _fit(Hypothesis((Component.parameter_error(thesis_plant, "xB"),)), 500.0, [0.55])
    assert "implausible against the measured value: re-measure xB" in explanation(setting, far, nominal)
    assert "implausible" not in explanation(setting, near, nominal)
    bare = Setting(_without_uncertainty(thesis_plant), {})
    assert "implausible" not in explanation(bare, far, nominal)


#: a quick blind case: four impulse speeds, three sine frequencies, four parameter errors on offer
QUICK = {"impulse_speeds": (2.0, 3.0, 4.0, 5.0), "sine_frequencies": (1.0, 2.0, 3.0)}
QUICK_PARAMETERS = ("IBxx", "IBzz", "IFyy", "IHzz")


@pytest.mark.slow
@pytest.mark.parametrize("name, seed", [("none", 1), ("fork_encoder_scale", 2)])
def test_uncertainty_tier_blind_case(thesis_plant, name: str, seed: int) -> None:
    # a bicycle drawn within its stated uncertainty (IBxx alone anywhere in 1.0-3.0 kg m^2) and
    # concealed: without an effect no effect is named; with one it is still named and sized.
    # bench/bench_blind.py --tier uncertainty runs the statistics
    from refbike.diagnosis.blind import QUIET_VERDICTS, blind_case

    r = blind_case(name, seed, thesis_plant, uncertainty_scale=1.0, parameters=QUICK_PARAMETERS, generate=QUICK)
    assert r.drawn and len(r.drawn) == len(uncertain_parameters(thesis_plant))
    assert any(abs(sigmas_from_stated(thesis_plant, k, v)) > 0.3 for k, v in r.drawn.items())
    if name == "none":
        assert r.verdict in QUIET_VERDICTS, (r.verdict, r.top_effects)
    assert r.passed, (r.verdict, r.top_effects, r.truth_parameters, r.magnitude_error)


@pytest.mark.slow
def test_a_plant_without_uncertainty_is_diagnosed_as_before(tmp_path, thesis_plant) -> None:
    # no stated uncertainty: no prior, no null, no spread; the contract's verdicts only
    from refbike.diagnosis.effects import ForkEncoderScale
    from refbike.diagnosis.report import diagnose
    from refbike.diagnosis.synthetic import generate_experiment
    from refbike.trials.manifest import load_experiment

    bare = _without_uncertainty(thesis_plant)
    gen = generate_experiment(tmp_path, bare, [ForkEncoderScale(0.8)], seed=3, **QUICK)
    report = diagnose(load_experiment(gen.manifest), parameters=QUICK_PARAMETERS)
    assert "parameter_uncertainty" not in report
    assert report["verdict"] in ("explained", "ambiguous")
    assert all("z_with_uncertainty" not in m and "parameter_spread" not in m for m in report["mismatch"])
    effects = [e for entry in report["ranking"] for e in entry["effects"]]
    assert all("sigmas" not in e for e in effects)
    for e in effects:  # parameter errors stay within today's +-30 % of nominal
        if e["effect"] == "parameter_error":
            (k, v), = e["parameters"].items()
            assert abs(v / bare[k] - 1) <= 0.3 + 1e-9
    top = {e["effect"]: e["parameters"] for e in report["ranking"][0]["effects"]}
    assert top["fork_encoder_scale"]["s"] == pytest.approx(0.8, rel=0.15 * 0.2 / 0.8)
