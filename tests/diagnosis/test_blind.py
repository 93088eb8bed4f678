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
