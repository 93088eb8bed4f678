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
