"""The shortcuts the like-for-like bias takes give what the step-by-step computations give."""

from __future__ import annotations

import numpy as np
import pytest

from refbike.diagnosis.discrete import free_response, lean_rate_rows, observed_start, sampled_loop
from refbike.diagnosis.effects import TireLateralSlip
from refbike.diagnosis.perturbation import perturbation
from refbike.diagnosis.predict import _sine_rows, _window_responses
from refbike.trials.frequency_response import sine_fit_response


def test_shared_lean_rate_rows_give_the_stepped_responses(thesis_plant, sil_only) -> None:
    loop = sampled_loop(thesis_plant, sil_only, 2.0, perturbation([TireLateralSlip(0.1, 12.0)]))
    rng = np.random.default_rng(5)
    rows = lean_rate_rows(loop, 120)
    for _ in range(3):
        z0 = rng.normal(size=loop.M.shape[0])
        np.testing.assert_allclose(free_response(loop, z0, 100, rows), free_response(loop, z0, 100), rtol=1e-10, atol=1e-12)
        measured = rng.normal(size=90)
        np.testing.assert_allclose(observed_start(loop, z0, [3, 4, 5, 6, 7], measured, rows),
                                   observed_start(loop, z0, [3, 4, 5, 6, 7], measured), rtol=1e-8, atol=1e-10)


def test_window_responses_are_the_recordings_sine_fits() -> None:
    rng = np.random.default_rng(2)
    a, b, f = 37, 437, 1.3
    n = np.arange(b)
    u = 0.4 * np.sin(2 * np.pi * f * n / 100.0 + 0.3) + 0.01 * rng.normal(size=b)
    y = np.stack([2.0 * np.sin(2 * np.pi * f * n / 100.0 - 1.0) + 0.001 * n + 0.05 * rng.normal(size=b),
                  0.1 * np.cos(2 * np.pi * f * n / 100.0) + 0.01 * rng.normal(size=b)])
    got = _window_responses(_sine_rows(a, b, 100.0, f), u[a:b], y[:, a:b])
    t = np.arange(a, b) / 100.0
    for row, (gain_db, phase_deg) in enumerate(got):
        want = sine_fit_response(t, u[a:b], y[row, a:b], f)
        assert gain_db == pytest.approx(want.gain_db, abs=1e-9)
        assert phase_deg == pytest.approx(want.phase_deg, abs=1e-7)
