"""Predictions: memoised gains and the observer for the tyre states the log lacks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from refbike.diagnosis.discrete import free_response, observed_start, sampled_loop
from refbike.diagnosis.effects import TireLateralSlip
from refbike.diagnosis.perturbation import perturbation
from refbike.diagnosis.predict import CachedController


def test_interpolated_matching_gains_equal_the_solved_ones(matching) -> None:
    cached = CachedController(matching)
    v = np.random.default_rng(3).uniform(0.9, 8.0, 200)
    F, G = cached.gains(v)
    F_exact, G_exact = matching.gains(v)
    np.testing.assert_allclose(F, F_exact, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(G, G_exact, rtol=1e-8, atol=1e-12)
    # the SIL kink at 6.5 m/s is evaluated exactly, not smoothed over
    near = np.array([6.49, 6.5, 6.51])
    np.testing.assert_allclose(cached.gains(near)[0], matching.gains(near)[0], rtol=1e-8, atol=1e-9)


def test_observer_recovers_the_tyre_ringing(thesis_plant, sil_only) -> None:
    # a slipping loop started with fork rate and tyre states the log does not hold: from the
    # logged states and the lean rate, the observer must find a start whose response is the true one
    p = perturbation([TireLateralSlip(0.1, 12.0)])
    loop = sampled_loop(thesis_plant, sil_only, 2.0, p)
    z_true = np.zeros(loop.M.shape[0])
    z_true[:8] = [0.01, 0.002, 0.4, 0.3, 0.05, 0.1, 20.0, -30.0]
    measured = free_response(loop, z_true, 100)
    unknown = [3, 4, 5, 6, 7]
    logged = z_true.copy()
    logged[unknown] = 0.0
    z = observed_start(loop, logged, unknown, measured)
    np.testing.assert_allclose(z, z_true, rtol=1e-6, atol=1e-6)
    # without the lean rate nothing is fitted, and the ringing is missed
    rest = observed_start(loop, logged, unknown, np.array([]))
    assert np.max(np.abs(free_response(loop, rest, 100) - measured)) > 0.02 * np.max(np.abs(measured))


def test_bode_prediction_is_like_for_like_with_a_start_transient(thesis_plant, matching) -> None:
    # a sine trial analysed from 0.5 s on still holds the weave's start transient: driven by the
    # trial's own hand torque, the model predicts the window's gains as measured; the
    # steady-state gain alone is off by more than the test's tolerance
    from refbike.diagnosis.observations import BodeObservation, Observations
    from refbike.diagnosis.predict import Model, Setting, estimator_bias, predict
    from refbike.diagnosis.simulate import QUIET, sine_trial
    from refbike.trials.frequency_response import sine_fit_response

    f = 1.5
    rec = sine_trial(thesis_plant, matching, 4.0, f, noise=QUIET, settle_s=0.5, periods=4)
    a, b = 50, rec.n_rows
    t = rec.time()[a:b]
    gains = [sine_fit_response(t, rec["hand_torque"][a:b], rec[c][a:b], f).gain_db for c in ("lean_rate", "fork_angle")]
    o = BodeObservation("mm", 4.0, f, gains[0], gains[1], 0.3, "sine", 0.01, (a, b), tuple(rec["hand_torque"][:b]))
    obs = Observations((), (o,), np.array([4.0]), np.array([4.0]), {"sigma": 0.1, "omega": 0.1, "bode_db": 0.25, "speed": 0.01})
    setting = Setting(thesis_plant, {"mm": matching}, fork_rate="exact")
    steady = predict(setting, Model(), obs)
    like = predict(setting, Model(), obs, estimator_bias(setting, Model(), obs))
    assert abs(like.lean_rate_db[0] - gains[0]) < 0.01 and abs(like.fork_angle_db[0] - gains[1]) < 0.01
    assert max(abs(steady.lean_rate_db[0] - gains[0]), abs(steady.fork_angle_db[0] - gains[1])) > 0.1


def test_model_fit_counts_when_only_its_interval_is_wide() -> None:
    # a heavily damped weave at 1.5 m/s: the noise-free model response holds other modes, so the
    # fit's interval is wide, yet the fit is what the recording's estimator reports for the window
    from refbike.diagnosis.predict import _usable
    from refbike.trials.weave_fit import fit_weave, weave_model
    t = np.arange(100) / 100.0
    fit = fit_weave(t, weave_model(t, -2.1, 3.45, -0.1, -0.45, 0.68))
    assert fit.accepted and _usable(fit)
    wide = dataclasses.replace(fit, accepted=False, reasons=("omega is too uncertain (95 % CI 2.43 to 4.47 rad/s)",))
    assert _usable(wide)
    bound = dataclasses.replace(fit, accepted=False, reasons=("omega is too uncertain (95 % CI 2.43 to 4.47 rad/s)",
                                                              "sigma ran into its bound (-10.00 rad/s): no decaying or growing oscillation"))
    assert not _usable(bound)


def test_phase_residuals_are_wrapped_and_standardised() -> None:
    # a measured phase of 179 deg against a predicted -179 deg is 2 deg off, not 358
    from refbike.diagnosis.fitting import residuals
    from refbike.diagnosis.observations import BodeObservation, Observations
    from refbike.diagnosis.predict import Prediction

    bode = (BodeObservation("sil", 4.0, 2.0, -10.0, -20.0, 0.5, "a.log", lean_rate_deg=179.0, fork_angle_deg=-90.0),)
    obs = Observations((), bode, np.array([4.0]), np.array([4.0]),
                       {"sigma": 0.1, "omega": 0.1, "bode_db": 0.5, "bode_deg": 2.0, "speed": 0.01})
    pred = Prediction(np.empty(0), np.empty(0), np.array([-10.5]), np.array([-20.0]), np.array([4.0]),
                      np.array([-179.0]), np.array([-80.0]))
    r = residuals(obs, pred, use_speed=False)
    assert r.tolist() == pytest.approx([1.0, 0.0, -1.0, -5.0])
    # a prediction without phases (they are optional): only the gains are compared
    assert residuals(obs, Prediction(np.empty(0), np.empty(0), np.array([-10.5]), np.array([-20.0]), np.array([4.0])),
                     use_speed=False).size == 2
