"""Blind suite: one concealed effect per experiment, named and sized by the diagnosis.

One case per effect here (a random detectable magnitude, fixed seed) and two effect-free cases;
``bench/bench_blind.py`` runs many seeds per effect and prints the rates.
"""

import pytest

from refbike.diagnosis.blind import BLIND_CASES, blind_case

CASES = [(name, 11) for name in BLIND_CASES if name != "tire_lateral_slip"] + [("none", 12)]


@pytest.mark.slow
@pytest.mark.parametrize("name, seed", CASES)
def test_concealed_effect_is_named_and_sized(thesis_plant, name, seed):
    result = blind_case(name, seed, thesis_plant)
    assert result.passed, (
        f"{name} {result.truth_parameters}: verdict {result.verdict}, top {result.top_effects}, "
        f"magnitude error {result.magnitude_error:.1%}")


@pytest.mark.slow
def test_concealed_tyre_slip_is_named_and_bracketed(thesis_plant):
    # tyre slip is named, and its two parameters' 95 % intervals hold the truth. The relaxation
    # length is only loosely determined by weave and 1-3 Hz Bode data (interval about +-25 %), so
    # the 15 % size criterion is not asked of it here (bench_blind.py reports the rate)
    result = blind_case("tire_lateral_slip", 11, thesis_plant)
    top = {e["effect"]: e for e in result.top_effects}
    assert result.named and result.verdict != "no_significant_mismatch", result.top_effects
    found = top["tire_lateral_slip"]
    for key, truth in result.truth_parameters.items():
        lo, hi = found["ci95"][key]
        assert lo <= truth <= hi, f"{key}: truth {truth:.4g} outside [{lo:.4g}, {hi:.4g}]"
    assert abs(found["parameters"]["cornering_stiffness"] / result.truth_parameters["cornering_stiffness"] - 1) < 0.15
