"""Blind suite: one concealed effect per experiment, named and sized by the diagnosis.

One case per effect here (a random detectable magnitude, fixed seed) and two effect-free cases;
``bench/bench_blind.py`` runs many seeds per effect and prints the rates.
"""

import pytest

from refbike.diagnosis.blind import BLIND_CASES, blind_case

CASES = [(name, 11) for name in BLIND_CASES] + [("none", 12)]


@pytest.mark.slow
@pytest.mark.parametrize("name, seed", CASES)
def test_concealed_effect_is_named_and_sized(thesis_plant, name, seed):
    result = blind_case(name, seed, thesis_plant)
    assert result.passed, (
        f"{name} {result.truth_parameters}: verdict {result.verdict}, top {result.top_effects}, "
        f"magnitude error {result.magnitude_error:.1%}")


@pytest.mark.slow
def test_concealed_tyre_slip_intervals_hold_the_truth(thesis_plant):
    # beyond the size: both parameters' 95 % intervals hold the truth. They are wide (relaxation
    # length about +-30 %) while the estimates land within 5 %: the scatter floors (0.1 rad/s,
    # 0.25 dB), set for real recordings, are 2-4x the synthetic trials' own scatter
    result = blind_case("tire_lateral_slip", 11, thesis_plant)
    found = {e["effect"]: e for e in result.top_effects}["tire_lateral_slip"]
    for key, truth in result.truth_parameters.items():
        lo, hi = found["ci95"][key]
        assert lo <= truth <= hi, f"{key}: truth {truth:.4g} outside [{lo:.4g}, {hi:.4g}]"
