"""The estimator's fast path for noise-free model responses: fit_weave's fit and refusals, cheaper."""

from __future__ import annotations

import numpy as np
import pytest

from refbike.trials.weave_fit import TOO_UNCERTAIN, fit_model_weave, fit_weave, weave_model

T1 = np.arange(100) / 100.0
T15 = np.arange(150) / 100.0
T04 = T1[:40]

#: noise-free responses as a prediction meets them: the weave plus other modes in the window, and
#: the start near the weave eigenvalue (name: t, q, start sigma, start omega)
RESPONSES = {
    "weave and a fast mode": (T1, weave_model(T1, -2.0, 6.0, 0.01, 0.3, -0.2) + 0.05 * np.exp(-25 * T1) * np.cos(30 * T1),
                              -2.1, 6.1),
    # the fit's intervals are wide (other modes): fit_weave refuses it as too uncertain only
    "weave and a capsize": (T15, weave_model(T15, -1.5, 7.5, 0.0, -0.4, 0.1) + 0.02 * np.exp(0.8 * T15), -1.6, 7.4),
    "damped weave at 1.5 m/s": (T1, weave_model(T1, -2.1, 3.45, -0.1, -0.45, 0.68) + 0.03 * np.exp(-8 * T1), -2.3, 3.3),
    # refused: omega runs into its bound, the window holds less than half a period
    "short damped window": (T04, weave_model(T04, -6.0, 3.0, 0.0, 0.2, 0.5) + 0.05 * np.exp(-12 * T04) * np.sin(20 * T04),
                            -6.0, 3.0),
    "no oscillation": (T1, 0.3 * np.exp(-3 * T1) + 0.1 * np.exp(-20 * T1), -3.0, 4.0),
    "too short for its period": (T1[:25], weave_model(T1[:25], -2.0, 6.0, 0.0, 0.3, -0.2), -2.0, 6.0),
}


def _start(t: np.ndarray, q: np.ndarray, sigma: float, omega: float) -> np.ndarray:
    e = np.exp(sigma * t)
    basis = np.column_stack([np.ones_like(t), e * np.sin(omega * t), e * np.cos(omega * t)])
    return np.array([sigma, omega, *np.linalg.lstsq(basis, q, rcond=None)[0]])


@pytest.mark.parametrize("name", RESPONSES)
def test_fast_path_gives_fit_weaves_fit_and_refusals(name: str) -> None:
    t, q, sigma0, omega0 = RESPONSES[name]
    p0 = _start(t, q, sigma0, omega0)
    full = fit_weave(t, q, p0=p0)
    fast = fit_model_weave(t, q, p0)
    # the same refusals, less the ones that judge the intervals
    assert fast.reasons == tuple(r for r in full.reasons if TOO_UNCERTAIN not in r)
    if fast.usable:
        # the same least-squares minimum: fit_weave's trust region stops within its tolerance
        # (xtol = ftol = 1e-8 relative) of it, which on these flat minima (other modes in the
        # window) is up to a few 1e-6 rad/s; 2e-5 rad/s is 1e-3 of a recorded weave's scatter
        assert fast.sigma == pytest.approx(full.sigma, abs=2e-5)
        assert fast.omega == pytest.approx(full.omega, abs=2e-5)
        assert fast.r_squared == pytest.approx(full.r_squared, abs=1e-6)


def test_refused_and_usable_cases_are_both_covered() -> None:
    # the table above must keep exercising both outcomes (and the interval-only refusal)
    outcomes = {name: fit_model_weave(t, q, _start(t, q, s, w)).usable for name, (t, q, s, w) in RESPONSES.items()}
    assert any(outcomes.values()) and not all(outcomes.values())
    t, q, s, w = RESPONSES["weave and a capsize"]
    full = fit_weave(t, q, p0=_start(t, q, s, w))
    assert not full.accepted and all(TOO_UNCERTAIN in r for r in full.reasons)


def test_fast_path_rejects_malformed_input() -> None:
    with pytest.raises(ValueError):
        fit_model_weave(T1[:9], np.zeros(9), (-2.0, 6.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        fit_model_weave(T1, np.zeros(99), (-2.0, 6.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        fit_model_weave(T1, np.full(100, np.nan), (-2.0, 6.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        fit_model_weave(T1, np.zeros(100), (-2.0, 6.0))
