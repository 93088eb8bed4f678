"""Compensation design against the sampled loop of a diagnosed model, and its safety gate."""

from __future__ import annotations

import numpy as np
import pytest

from refbike.diagnosis.compensate import (
    COULOMB_FRACTION,
    FRICTION_AMPLITUDES,
    DiagnosedModel,
    design_compensation,
    diagnosed_model,
    tanh_describing_damping,
)
from refbike.diagnosis.effects import make_effect
from refbike.diagnosis.safety_models import check_compensated
from refbike.dynamics.compensation import Compensation

SPEEDS = np.arange(1.0, 6.01, 0.5)


def _dm(*effects, ci=None) -> DiagnosedModel:
    eff = tuple(make_effect(n, p) for n, p in effects)
    return DiagnosedModel(eff, tuple(ci or [{} for _ in eff]))


@pytest.mark.parametrize("effect, entry", [
    (("motor_torque_gain", {"k": 0.85}), {"motor_torque_gain": 0.85}),
    (("fork_encoder_scale", {"s": 0.82}), {"fork_encoder_scale": 0.82}),
    (("steer_viscous_friction", {"c": 0.3}), {"steer_viscous_friction": 0.3}),
    (("speed_sensor_calibration", {"slope": 1.066, "offset": -0.128}), {"speed_sensor": {"slope": 1.066, "offset": -0.128}}),
])
def test_invertible_effects_are_inverted_and_the_weave_restored(matching, effect, entry) -> None:
    result = design_compensation(matching, _dm(effect), speeds=SPEEDS)
    assert result.compensation.to_dict() == entry
    p = result.predicted
    plain, comp = np.array(p["error_plain"], dtype=float), np.array(p["error_compensated"], dtype=float)
    inside = (np.array(p["speeds"]) >= 2) & (np.array(p["speeds"]) <= 5)
    assert plain[inside].max() > 0.02  # the plain table misses the reference
    assert comp[inside].max() < 0.005


def test_delay_is_designed_for_not_inverted(matching) -> None:
    result = design_compensation(matching, _dm(("control_delay", {"tau": 0.012})), speeds=SPEEDS)
    assert result.compensation.to_dict() == {}
    p = result.predicted
    ridden = np.array(p["speeds"]) <= 5.0
    comp = np.array(p["error_compensated"], dtype=float)[ridden]
    plain = np.array(p["error_plain"], dtype=float)[ridden]
    assert np.all(comp < 0.2 * plain)
    assert any("delay" in u for u in result.uncompensable)
    plain_only = design_compensation(matching, _dm(("control_delay", {"tau": 0.012})), speeds=SPEEDS, optimise=False)
    assert max(plain_only.predicted["error_compensated"]) > 0.03  # the rows' re-design did the work


def test_coulomb_is_cancelled_only_in_part(matching) -> None:
    dm = _dm(("steer_coulomb_friction", {"tau": 0.3}), ci=[{"tau": (0.26, 0.34)}])
    result = design_compensation(matching, dm, speeds=SPEEDS)
    c = result.compensation
    assert c.coulomb_tau == pytest.approx(min(COULOMB_FRACTION * 0.3, 0.26))
    assert c.coulomb_width >= 0.02
    # the net friction stays dissipative at every amplitude (the describing-function margin)
    for a in (0.01, 0.1, 1.0, 10.0):
        assert 4 * 0.3 / (np.pi * a) > tanh_describing_damping(c.coulomb_tau, c.coulomb_width, a)
    assert check_compensated(matching, dm, result).passed


def test_parameter_error_re_solves_the_matching(matching) -> None:
    result = design_compensation(matching, _dm(("parameter_error", {"IBxx": 2.0})), speeds=SPEEDS)
    assert any("re-solved" in n for n in result.notes)
    p = result.predicted
    ridden = np.array(p["speeds"]) <= 5.0
    comp, plain = np.array(p["error_compensated"], dtype=float)[ridden], np.array(p["error_plain"], dtype=float)[ridden]
    assert np.all(comp < 0.1 * plain)


def test_gate_refuses_a_table_unstable_under_the_diagnosed_model(matching) -> None:
    dm = _dm(("motor_torque_gain", {"k": 0.85}))
    result = design_compensation(matching, dm, speeds=SPEEDS)
    assert check_compensated(matching, dm, result).passed
    # the same table on a bike with a long delay it was not designed for
    worse = _dm(("motor_torque_gain", {"k": 0.85}), ("control_delay", {"tau": 0.06}))
    report = check_compensated(matching, worse, result)
    assert not report.passed
    assert any(f.startswith("stability under the diagnosed model") for f in report.failures())


def test_gate_refuses_a_tanh_slope_that_destabilises_the_nominal_bike(matching) -> None:
    dm = _dm(("steer_coulomb_friction", {"tau": 0.3}))
    result = design_compensation(matching, dm, speeds=SPEEDS, optimise=False)
    steep = type(result)(result.table, Compensation(coulomb_tau=1.0, coulomb_width=0.01))
    report = check_compensated(matching, dm, steep)
    assert not report.passed and any(f.startswith("stability") for f in report.failures())


def test_edges_cover_every_interval_end() -> None:
    report = {"verdict": "explained", "ranking": [{"label": "x", "effects": [
        {"effect": "fork_encoder_scale", "parameters": {"s": 0.8}, "ci95": {"s": [0.78, 0.82]}},
        {"effect": "motor_torque_gain", "parameters": {"k": 0.9}, "ci95": {"k": [0.85, 0.95]}, "scope": "all"}]}]}
    dm = diagnosed_model(report)
    edges = dm.edges()
    assert len(edges) == 4
    assert sorted(round(m.perturbation.fork_scale, 3) for _, m in edges) == [0.78, 0.8, 0.8, 0.82]
    with pytest.raises(ValueError, match="ranking"):
        diagnosed_model({"ranking": []})


def _weave_errors(matching, dm, result, v, amplitudes):
    """Relative weave error under the diagnosed model, plain and compensated, per steer-rate amplitude."""
    from refbike.diagnosis.compensate import _loop, _target
    from refbike.diagnosis.discrete import discrete_weave
    from refbike.dynamics.gain_table import TableController

    (t,), _ = _target(matching, np.array([v]))
    model = dm.model()
    plain = [discrete_weave(_loop(matching.plant, matching, None, model, v, a, 100.0), t) for a in amplitudes]
    comp = [discrete_weave(_loop(matching.plant, TableController(result.table), result.compensation, model, v, a, 100.0), t)
            for a in amplitudes]
    return np.abs(np.array(plain) - t) / abs(t), np.abs(np.array(comp) - t) / abs(t)


def test_coulomb_compensation_helps_at_low_speed_and_is_never_worse(matching) -> None:
    # a friction level and reference the bench does not use (the thesis fixture's design, 0.15 N m)
    dm = _dm(("steer_coulomb_friction", {"tau": 0.15}), ci=[{"tau": (0.13, 0.17)}])
    result = design_compensation(matching, dm, speeds=SPEEDS)
    c = result.compensation
    assert 0 < c.coulomb_tau <= 0.13
    amplitudes = FRICTION_AMPLITUDES
    for v in (2.0, 3.0, 4.0):
        plain, comp = _weave_errors(matching, dm, result, v, amplitudes)
        assert np.all(comp <= plain + 1e-3), (v, plain, comp)
    plain, comp = _weave_errors(matching, dm, result, 2.0, amplitudes)
    assert np.mean(comp) < 0.75 * np.mean(plain)  # the tanh term cancels a real part of the friction at 2 m/s
    p = result.predicted
    assert all(ec <= ep + 1e-3 for ec, ep in zip(p["error_compensated"], p["error_plain"]) if ec is not None)
    # the slope at rest stays within what every row stands: the gate passes with the tanh linearised
    assert check_compensated(matching, dm, result).passed


def test_coulomb_falls_back_when_the_tanh_cannot_help(matching) -> None:
    from refbike.diagnosis.compensate import _choose_coulomb, _loop, _target
    from refbike.diagnosis.discrete import discrete_weave

    dm = _dm(("steer_coulomb_friction", {"tau": 0.2}))
    model = dm.model()
    grid = np.array([2.0, 3.0, 4.0])
    F0, G0 = matching.gains(grid)
    _, bode = _target(matching, grid)
    # a target the plain table already meets with all its friction at 1 rad/s: any cancellation moves away from it
    target = np.array([discrete_weave(_loop(matching.plant, matching, None, model, v, 1.0, 100.0), -2 + 7j) for v in grid])
    comp = Compensation(coulomb_tau=0.18)
    ones = np.ones(grid.size, dtype=bool)
    choice = _choose_coulomb(matching.plant, comp, model, grid, F0, G0, target, bode, ones, ones, 100.0, 0.5, amplitudes=(1.0,))
    assert choice.slope == 0 and choice.compensation.coulomb_tau == 0
    assert "not compensated" in choice.notes[0]
    # and the same rows with the reference as target: the tanh is kept
    ref, _ = _target(matching, grid)
    kept = _choose_coulomb(matching.plant, comp, model, grid, F0, G0, ref, bode, ones, ones, 100.0, 0.5, amplitudes=(1.0,))
    assert kept.slope > 0 and kept.compensation.coulomb_tau == pytest.approx(0.18)


def test_within_parameter_uncertainty_still_compensates_the_best_model(matching) -> None:
    report = {"verdict": "within_parameter_uncertainty",
              "ranking": [{"label": "lean_rate_gyro_scale", "effects": [
                  {"effect": "lean_rate_gyro_scale", "parameters": {"s": 1.15}, "ci95": {"s": [1.14, 1.16]}}]}],
              "parameter_uncertainty": {"null": {"values": {"IBxx": 1.2, "zB": -0.66}}}}
    dm = diagnosed_model(report)
    assert [e.name for e in dm.effects] == ["lean_rate_gyro_scale"]
    assert "within parameter uncertainty" in dm.source
    (name, alt), = dm.alternatives
    assert dm.model(alt).perturbation.plant_changes == {"IBxx": 1.2, "zB": -0.66}
    result = design_compensation(matching, dm, speeds=SPEEDS)
    assert result.compensation.to_dict() == {"lean_rate_gyro_scale": 1.15}
    p = result.predicted
    assert max(e for e in p["error_compensated"] if e is not None) < 0.01 < max(e for e in p["error_plain"] if e is not None)
    gate = check_compensated(matching, dm, result)
    assert any(c.name == f"stability under {name}" for c in gate.checks)


def test_tanh_describing_function_is_bounded_by_its_slope_and_the_relay() -> None:
    # the width rule rests on N_t(A) <= tau / width (its slope at rest) and N_t(A) < 4 tau / (pi A)
    tau, width = 0.2, 0.8
    amplitudes = np.geomspace(1e-3, 50.0, 40)
    n = np.array([tanh_describing_damping(tau, width, a) for a in amplitudes])
    assert np.all(n <= tau / width * (1 + 1e-9)) and np.all(n < 4 * tau / (np.pi * amplitudes))
    assert n[0] == pytest.approx(tau / width, rel=1e-3) and np.all(np.diff(n) < 0)
