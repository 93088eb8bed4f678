"""Weave fits: the thesis's numbers reproduced, and the default estimator on simulated responses."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest

from refbike.trials.errors import FitRefused
from refbike.trials.weave_fit import fit_weave, weave_model

#: domain brief section 4: mean (sigma, omega) of the thesis's own fits per controller and speed
THESIS_MEANS = {
    "sil": {1.5: (-2.44, 6.79), 2.0: (-2.98, 7.03), 2.5: (-2.75, 7.33), 3.0: (-2.64, 7.89), 3.5: (-2.36, 8.40),
            4.0: (-2.28, 8.40), 4.5: (-2.12, 8.17), 5.0: (-1.96, 7.91)},
    "mm": {1.5: (-1.97, 5.89), 2.0: (-3.08, 7.18), 2.5: (-2.55, 6.97), 3.0: (-2.23, 7.32), 3.5: (-1.87, 7.45),
           4.0: (-1.61, 6.87), 4.5: (-1.35, 6.49), 5.0: (-1.12, 5.83)},
}
CASES = [(c, v) for c in THESIS_MEANS for v in THESIS_MEANS[c]]


@pytest.fixture(scope="module")
def thesis_fits(experiment, recordings):
    out = defaultdict(list)
    for trial in experiment.trials:
        if trial.kind != "impulse":
            continue
        lean_rate = recordings[trial.file]["lean_rate"]
        for w in experiment.windows[trial.file]:
            q = lean_rate[w.start:w.stop]
            fit = fit_weave(np.arange(q.size) / experiment.sample_rate_hz, q, method="thesis")
            out[(trial.controller, trial.speed_mps)].append((fit.sigma, fit.omega))
    return {k: np.mean(v, axis=0) for k, v in out.items()}


def _low_speed_sigma(controller, speed):
    # Per-window thesis fits at 1.5 m/s (sigma / omega, rad/s), windows of analysis-windows.json, raw lean rate:
    #   off: 4486 -6.44/7.38, 5420 -4.54/7.84, 6325 -3.67/8.20, 7349 -3.60/7.59, 8984 -4.85/5.71,
    #        9750 -3.90/5.86, 10600 -8.00/7.54, 10603 -5.19/4.94  -> mean -5.02/6.88
    #   on:  4047 -12.66/2.92, 4947 -6.27/6.67, 5868 -3.54/6.04, 6755 -3.26/6.73, 7658 -4.67/7.09 -> mean -6.08/5.89
    # Every other speed matches the brief to 0.005 in both parts, and so does omega here: on exactly (5.890), off
    # exactly (6.789) once the 10600 window (a near-duplicate of 10603) is left out, which pins the windows, the
    # signal and the fit. But every single window's sigma is <= -3.26 (on) / -3.60 (off), so no subset, exclusion
    # of failed fits, median or mean can reach -1.97 / -2.44. Also tried (thesis script kooijman_eig_fit.py,
    # mechmotum/sbw_bicycle_with_model_matching): its per-window starts, 100/150/200-row and the script's older
    # full-response windows, the 1 Hz first-order high-pass of its older version (-3.41/6.62 and -3.62/6.30),
    # its 10 Hz Butterworth with offset 2, lean angle, and the theoretical weave eigenvalue (-3.39/5.53 and
    # -3.22/5.29): none gives the brief's sigma with its omega. Blocked on the brief's 1.5 m/s sigma values;
    # strict so a corrected brief or window file shows up.
    return pytest.mark.xfail(strict=True, reason="brief's 1.5 m/s sigma (-2.44/-1.97) not reproducible: every window's "
                             "thesis fit has sigma <= -3.6 / -3.3 while mean omega matches the brief") \
        if speed == 1.5 else ()


@pytest.mark.parametrize("controller, speed", CASES)
def test_thesis_method_reproduces_mean_omega(thesis_fits, controller, speed):
    assert thesis_fits[(controller, speed)][1] == pytest.approx(THESIS_MEANS[controller][speed][1], abs=0.1)


@pytest.mark.parametrize("controller, speed", [pytest.param(c, v, marks=_low_speed_sigma(c, v)) for c, v in CASES])
def test_thesis_method_reproduces_mean_sigma(thesis_fits, controller, speed):
    assert thesis_fits[(controller, speed)][0] == pytest.approx(THESIS_MEANS[controller][speed][0], abs=0.1)


def _simulated(seed: int, duration_s: float = 1.0, noise: float = 0.014):
    """Damped sinusoid + offset, sampled at 100 Hz with the logs' white noise and 5-decimal quantisation."""
    rng = np.random.default_rng(seed)
    lam = complex(rng.uniform(-3.0, -1.0), rng.uniform(5.5, 8.5))
    t = np.arange(int(round(duration_s * 100))) / 100.0
    phase, amplitude = rng.uniform(0, 2 * np.pi), rng.uniform(0.5, 1.0)
    q = weave_model(t, lam.real, lam.imag, rng.uniform(-0.05, 0.05), amplitude * np.cos(phase), amplitude * np.sin(phase))
    return t, np.round(q + rng.normal(0.0, noise, t.size), 5), lam


def test_default_estimator_recovers_eigenvalue_within_2_percent():
    errors, covered = [], 0
    for seed in range(200):
        t, q, lam = _simulated(seed, duration_s=1.5)
        fit = fit_weave(t, q)
        assert fit.accepted, fit.reasons
        errors.append(abs(fit.eigenvalue - lam) / abs(lam))
        covered += fit.ci95_omega[0] <= lam.imag <= fit.ci95_omega[1]
    errors = np.array(errors)
    assert errors.max() < 0.02, f"worst relative error {errors.max():.4f}"
    assert 0.85 <= covered / 200 <= 1.0  # the 95 % interval is honest


def test_default_estimator_on_one_second_windows():
    # 1 s windows as on the bike: the noise floor leaves a few seeds just above 2 %
    errors = np.array([abs(fit_weave(t, q).eigenvalue - lam) / abs(lam) for t, q, lam in map(_simulated, range(200))])
    assert np.quantile(errors, 0.95) < 0.02
    assert np.median(errors) < 0.01


def test_pure_noise_is_refused_with_reasons():
    rng = np.random.default_rng(3)
    t = np.arange(100) / 100
    fit = fit_weave(t, rng.normal(0, 0.02, t.size))
    assert not fit.accepted and fit.reasons
    with pytest.raises(FitRefused, match="refused"):
        fit.require_accepted()


def test_exponential_without_oscillation_is_refused():
    t = np.arange(100) / 100
    q = 0.5 * np.exp(-3 * t) + np.random.default_rng(0).normal(0, 0.005, t.size)
    fit = fit_weave(t, q)
    assert not fit.accepted


def test_malformed_input():
    with pytest.raises(ValueError, match="differ"):
        fit_weave(np.arange(20), np.arange(21))
    with pytest.raises(ValueError, match="method"):
        fit_weave(np.arange(20), np.arange(20), method="magic")
