"""Blind suite: one concealed effect per experiment, named and sized by the diagnosis.

One case per effect here (a random detectable magnitude, fixed seed) except viscous friction and
control delay, which the two-effect case names and sizes together, and one effect-free case; the
suite's time limit allows no more. ``bench/bench_blind.py`` runs every effect, the effect-free
case included, over many seeds and prints the rates.
"""

import pytest

from refbike.diagnosis.blind import BLIND_CASES

# the tyre case and its intervals share one diagnosis (``blind_result``): one xdist worker runs both
_TYRE = pytest.mark.xdist_group("blind-tire_lateral_slip")
IN_PAIR = {"steer_viscous_friction", "control_delay"}  # test_two_concealed_effects_and_nothing_else
CASES = [pytest.param(name, 11, marks=_TYRE) if name == "tire_lateral_slip" else (name, 11)
         for name in BLIND_CASES if name not in IN_PAIR | {"none"}]
CASES += [("none", 12)]


@pytest.mark.slow
@pytest.mark.parametrize("name, seed", CASES)
def test_concealed_effect_is_named_and_sized(blind_result, name, seed):
    result = blind_result(name, seed)
    assert result.passed, (
        f"{name} {result.truth_parameters}: verdict {result.verdict}, top {result.top_effects}, "
        f"magnitude error {result.magnitude_error:.1%}")


@pytest.mark.slow
@_TYRE
def test_concealed_tyre_slip_intervals_hold_the_truth(blind_result):
    # beyond the size: both parameters' 95 % intervals hold the truth. They are wide (relaxation
    # length about +-30 %) while the estimates land within 5 %: the scatter floors (0.1 rad/s,
    # 0.25 dB), set for real recordings, are 2-4x the synthetic trials' own scatter
    result = blind_result("tire_lateral_slip", 11)
    found = {e["effect"]: e for e in result.top_effects}["tire_lateral_slip"]
    for key, truth in result.truth_parameters.items():
        lo, hi = found["ci95"][key]
        assert lo <= truth <= hi, f"{key}: truth {truth:.4g} outside [{lo:.4g}, {hi:.4g}]"


@pytest.mark.slow
def test_another_bicycle_with_long_tyre_relaxation(tmp_path, benchmark):
    # the Meijaard benchmark bicycle, matching off, at 4-6 m/s (the thesis SIL gains do not hold
    # it below), with a literature tyre (0.25 m, 12 per rad): named and sized like the thesis bike's
    from refbike.diagnosis.effects import TireLateralSlip
    from refbike.diagnosis.report import diagnose
    from refbike.diagnosis.synthetic import generate_experiment
    from refbike.trials.manifest import load_experiment

    gen = generate_experiment(tmp_path, benchmark, [TireLateralSlip(0.25, 12.0)], seed=7,
                              impulse_speeds=(4.0, 4.5, 5.0, 5.5, 6.0), sine_speed=5.0, matching=None)
    report = diagnose(load_experiment(gen.manifest))
    assert report["verdict"] == "explained"
    (tyre,) = [e for e in report["ranking"][0]["effects"] if e["effect"] == "tire_lateral_slip"]
    assert tyre["parameters"]["relaxation_length"] == pytest.approx(0.25, rel=0.15)
    assert tyre["parameters"]["cornering_stiffness"] == pytest.approx(12.0, rel=0.15)


@pytest.mark.slow
def test_two_concealed_effects_and_nothing_else(tmp_path, thesis_plant):
    # delay and viscous friction together: both named and sized, and no third component. A parameter
    # error (xH about +1.4 %) is the one that rides along when the growth step's gain comes from
    # re-optimising the other two; the backward elimination, warm-started, is what drops it
    from refbike.diagnosis.effects import ControlDelay, SteerViscousFriction
    from refbike.diagnosis.report import diagnose
    from refbike.diagnosis.synthetic import generate_experiment
    from refbike.trials.manifest import load_experiment

    gen = generate_experiment(tmp_path, thesis_plant, [ControlDelay(0.012), SteerViscousFriction(0.3)], seed=31)
    report = diagnose(load_experiment(gen.manifest))
    top = {e["effect"]: e["parameters"] for e in report["ranking"][0]["effects"]}
    assert set(top) == {"control_delay", "steer_viscous_friction"}, top
    assert top["control_delay"]["tau"] == pytest.approx(0.012, rel=0.15)
    assert top["steer_viscous_friction"]["c"] == pytest.approx(0.3, rel=0.15)
