"""Predictions: memoised gains and the observer for the tyre states the log lacks."""

from __future__ import annotations

import numpy as np

from refbike.diagnosis.discrete import free_response, observed_start, sampled_loop
from refbike.diagnosis.effects import TireLateralSlip, perturbation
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


def test_weave_fit_is_kept_when_nearer_the_weave_than_any_other_mode() -> None:
    from refbike.diagnosis.predict import _nearest_mode
    weave, fast, slow = complex(-3.7, 4.1), complex(-8.0, 40.0), complex(-1.0, 0.5)
    modes = np.array([weave, fast, slow])
    # a heavily damped weave fitted over 1 s: 30 % off in frequency, still the weave
    assert _nearest_mode(complex(-2.4, 5.4), weave, modes)
    # its damping fitted far off (nearer the slow mode in the plane), its frequency the weave's
    assert _nearest_mode(complex(-1.2, 4.0), complex(-4.7, 4.8), np.array([complex(-4.7, 4.8), complex(-1.5, 2.2)]))
    assert not _nearest_mode(complex(-6.0, 35.0), weave, modes)
    assert not _nearest_mode(complex(-2.0, -1.0), weave, modes)
