"""The effect library and the linear loop with effects."""

from __future__ import annotations

import numpy as np
import pytest

from refbike.diagnosis.effects import (
    EFFECT_TYPES,
    ForkEncoderScale,
    MotorTorqueGain,
    ParameterErrorEffect,
    SpeedSensorCalibration,
    SteerViscousFriction,
    TireLateralSlip,
    make_effect,
)
from refbike.diagnosis.perturbation import EffectLoop, Perturbation, perturbation
from refbike.dynamics.closed_loop import ClosedLoop, frequency_response

VOCABULARY = {
    "steer_viscous_friction": {"c": 0.2}, "steer_coulomb_friction": {"tau": 0.15}, "motor_torque_gain": {"k": 0.9},
    "fork_encoder_scale": {"s": 0.8}, "lean_rate_gyro_scale": {"s": 1.05},
    "speed_sensor_calibration": {"slope": 1.06619, "offset": -0.12762}, "control_delay": {"tau": 0.01},
    "parameter_error": {"IBxx": 2.0}, "tire_lateral_slip": {"relaxation_length": 0.2, "cornering_stiffness": 14.0},
}
SPEEDS = np.array([1.5, 2.0, 3.0, 4.0, 5.0])


def test_vocabulary_complete_and_round_trips() -> None:
    assert set(VOCABULARY) == set(EFFECT_TYPES)
    for name, params in VOCABULARY.items():
        e = make_effect(name, params)
        assert e.name == name
        assert e.as_dict() == {"effect": name, "parameters": params}


@pytest.mark.parametrize("name", [n for n in VOCABULARY if n != "parameter_error"])
def test_bounds_contain_prior_and_neutral(name: str) -> None:
    cls = EFFECT_TYPES[name]
    for key, (lo, hi) in cls.PRIOR.items():
        blo, bhi = cls.BOUNDS[key]
        assert blo <= lo < hi <= bhi
    for key, value in cls.NEUTRAL.items():
        assert cls.BOUNDS[key][0] <= value <= cls.BOUNDS[key][1]


def test_out_of_bounds_and_unknown_refused() -> None:
    with pytest.raises(ValueError, match="motor_torque_gain.k"):
        MotorTorqueGain(k=-1.0)
    with pytest.raises(ValueError, match="unknown"):
        make_effect("steer_viscous_friction", {"d": 1.0})
    with pytest.raises(ValueError, match="unknown"):
        make_effect("wind", {})
    with pytest.raises(ValueError, match="tire_lateral_slip: given twice"):
        perturbation([TireLateralSlip(), TireLateralSlip()])
    with pytest.raises(ValueError, match="relaxation_length"):
        TireLateralSlip(relaxation_length=0.0)


def test_parameter_error_prior_relative_to_nominal(thesis_plant) -> None:
    e = ParameterErrorEffect(parameter="IBxx", value=2.0)
    lo, hi = e.prior_for(thesis_plant)["IBxx"]
    assert lo == pytest.approx(0.5 * thesis_plant["IBxx"]) and hi == pytest.approx(2 * thesis_plant["IBxx"])


def test_neutral_loop_equals_closed_loop(thesis_plant, sil_only, matching) -> None:
    for ctl in (sil_only, matching):
        A0, B0 = ClosedLoop(thesis_plant, ctl).matrices(SPEEDS)
        A1, B1 = EffectLoop(thesis_plant, ctl).matrices(SPEEDS)
        np.testing.assert_allclose(A1, A0, atol=1e-12)
        np.testing.assert_allclose(B1, B0, atol=1e-12)


def test_speed_calibration_equals_measured_speed(thesis_plant, matching) -> None:
    cal = SpeedSensorCalibration(slope=1.06619, offset=-0.12762)
    A0, _ = ClosedLoop(thesis_plant, matching, measured_speed=lambda v: 1.06619 * v - 0.12762).matrices(SPEEDS)
    A1, _ = EffectLoop(thesis_plant, matching, perturbation([cal])).matrices(SPEEDS)
    np.testing.assert_allclose(A1, A0, atol=1e-12)


def test_parameter_error_changes_plant_not_gains(thesis_plant, matching) -> None:
    """True plant IBxx 2.0, gains designed from nominal: equals ClosedLoop(true plant, nominal design)."""
    true = thesis_plant.with_values({"IBxx": 2.0})
    A0, B0 = ClosedLoop(true, matching).matrices(SPEEDS)
    A1, B1 = EffectLoop(thesis_plant, matching, perturbation([ParameterErrorEffect("IBxx", 2.0)])).matrices(SPEEDS)
    np.testing.assert_allclose(A1, A0, atol=1e-12)
    np.testing.assert_allclose(B1, B0, atol=1e-12)
    assert not np.allclose(A1, ClosedLoop(thesis_plant, matching).matrices(SPEEDS)[0])


def _weave(loop, v: float) -> complex:
    ev = np.linalg.eigvals(loop(np.array([v]))[0])
    osc = ev[ev.imag > 0.5]
    return complex(osc[np.argmin(np.abs(osc.imag - 9.0))])


@pytest.mark.parametrize("v", [2.0, 3.0, 4.0, 5.0])
def test_viscous_friction_damps_weave(thesis_plant, sil_only, v: float) -> None:
    base = _weave(EffectLoop(thesis_plant, sil_only), v)
    damped = _weave(EffectLoop(thesis_plant, sil_only, perturbation([SteerViscousFriction(0.3)])), v)
    # negative damping lies outside the effect's bounds, but the loop takes any viscous term
    negative = _weave(EffectLoop(thesis_plant, sil_only, Perturbation(viscous=-0.1)), v)
    assert damped.real < base.real < negative.real
    assert damped.imag < base.imag  # friction also lowers the weave frequency


def test_motor_gain_scales_whole_command(thesis_plant, matching) -> None:
    k = 0.9
    A0, B0 = EffectLoop(thesis_plant, matching).matrices([4.0])
    A1, B1 = EffectLoop(thesis_plant, matching, perturbation([MotorTorqueGain(k)])).matrices([4.0])
    from refbike.dynamics.whipple import state_space
    A, _ = state_space(thesis_plant, [4.0])
    np.testing.assert_allclose(A1 - A, k * (A0 - A), atol=1e-12)
    np.testing.assert_allclose(B1[..., 1], k * B0[..., 1], atol=1e-12)


def test_encoder_scale_changes_feedback_only(thesis_plant, matching) -> None:
    """What the controller sees is scaled; the lean-rate/fork ratio of the true states then moves
    only through the loop. (The flat +1.94 dB shift of the *logged* ratio is tested in the simulator.)"""
    A1, _ = EffectLoop(thesis_plant, matching, perturbation([ForkEncoderScale(0.8)])).matrices([4.0])
    A0, _ = EffectLoop(thesis_plant, matching).matrices([4.0])
    diff = A1 - A0
    np.testing.assert_allclose(diff[..., :, [0, 2]], 0.0, atol=1e-12)
    fr = frequency_response(EffectLoop(thesis_plant, matching, perturbation([ForkEncoderScale(0.8)])), 4.0, [1.0, 2.0])
    assert np.all(np.isfinite(fr.gain_db["lean_rate"]))


def test_generator_refuses_effects_that_make_a_trial_unstable(thesis_plant, tmp_path) -> None:
    # a 0.3 m relaxation length makes the SIL loop wobble at 1.5 m/s: no lab could record it
    from refbike.diagnosis.synthetic import generate_experiment
    with pytest.raises(ValueError, match=r"sil loop diverges at 1.5 m/s"):
        generate_experiment(tmp_path, thesis_plant, [TireLateralSlip(relaxation_length=0.3, cornering_stiffness=10.0)])
    assert not list(tmp_path.rglob("*.log"))


def test_every_effect_states_itself_with_its_numbers(thesis_plant) -> None:
    for name, params in VOCABULARY.items():
        text = make_effect(name, params).sentence(thesis_plant)
        assert isinstance(text, str) and text, name
        first = next(iter(params.values()))
        assert f"{first:.3g}" in text or f"{1000 * first:.3g}" in text or f"{first:.4g}" in text, (name, text)
    assert "instead of 9.2" in make_effect("parameter_error", {"IBxx": 2.0}).sentence({"IBxx": 9.2})
    assert "beyond the SIL part" in make_effect("motor_torque_gain", {"k": 0.9}, scope="except_sil").sentence({})
    with pytest.raises(ValueError, match="scope"):
        make_effect("fork_encoder_scale", {"s": 0.9}, scope="except_sil")


@pytest.mark.parametrize("name", [n for n in VOCABULARY if n != "parameter_error"])
def test_start_and_blind_range_inside_bounds(name: str) -> None:
    cls = EFFECT_TYPES[name]
    assert set(cls.START) == set(cls.BOUNDS) == set(cls.BLIND)
    for key, (lo, hi) in cls.BOUNDS.items():
        assert lo <= cls.START[key] <= hi
        blo, bhi = cls.BLIND[key]
        assert lo <= blo < bhi <= hi
