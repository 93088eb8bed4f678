"""Matchability and the dependent-parameter solver against the thesis reference."""

import numpy as np
import pytest

from refbike.dynamics.errors import MatchingInfeasible, ParameterError
from refbike.dynamics.matching import matching_residual, solve_reference, suggest_dependent_sets

DEP = ["IRyy", "IBxx", "IBxz", "IFyy", "zB"]
CHANGE = {"c": 0.0763}


def sig4(x):
    return float(f"{x:.4g}")


def test_table_3_1_reference_at_5_mps(thesis_plant):
    ref = solve_reference(thesis_plant, CHANGE, DEP, 5.0)
    table = {"IRyy": 0.2618, "IBxx": 1.640, "IBxz": 1.040, "IFyy": 0.02594, "zB": -0.698}
    assert {k: sig4(v) for k, v in ref.values.items()} == table
    # exact at 5 m/s, not elsewhere
    at5 = matching_residual(thesis_plant, ref.reference(), [5.0])
    assert np.max(np.abs(at5)) < 1e-10
    assert ref.residual > 0.1


def test_each_speed_matches_the_firmware_values(thesis_plant):
    ref = solve_reference(thesis_plant, CHANGE, DEP, "each_speed", speeds=[1, 2, 5, 8])
    np.testing.assert_allclose(ref.per_speed["IRyy"], [0.12596, 0.23208, 0.26179, 0.26524], atol=6e-6)
    np.testing.assert_allclose(ref.per_speed["IFyy"], [0.035256, 0.027977, 0.025939, 0.025703], atol=6e-7)
    assert ref.residual < 1e-9
    # re-solving at an arbitrary speed agrees with the table's neighbourhood
    assert ref.reference_at(5.0)["IRyy"] == pytest.approx(0.26179, abs=1e-5)


def test_all_speeds_fails_naming_K0_12_and_suggests_sets(thesis_plant):
    with pytest.raises(MatchingInfeasible) as err:
        solve_reference(thesis_plant, CHANGE, DEP, "all_speeds")
    assert "K0_12" in str(err.value)
    assert err.value.failing == ["K0_12"]
    assert err.value.suggestions, "expected sets that can match"
    for s in err.value.suggestions:
        ok = solve_reference(thesis_plant, CHANGE, s["dependent"], "all_speeds")
        assert ok.residual < 1e-9
    changes = [s["change"] for s in err.value.suggestions]
    assert all(a <= b + 1e-9 for a, b in zip(changes, changes[1:]))


def test_all_speeds_with_xB(thesis_plant):
    ref = solve_reference(thesis_plant, CHANGE, DEP + ["xB"], "all_speeds")
    assert ref.residual < 1e-9
    want = {"xB": 0.4861, "IBxz": 0.6886, "IRyy": 0.2674, "IFyy": 0.02555, "IBxx": 1.64, "zB": -0.698}
    assert {k: sig4(ref.values[k]) for k in want} == want


def test_suggestions_rank_smaller_changes_first(thesis_plant):
    ranked = suggest_dependent_sets(thesis_plant, CHANGE, DEP)
    xb = next(s for s in ranked + suggest_dependent_sets(thesis_plant, CHANGE, DEP, limit=100) if "xB" in s["dependent"])
    assert ranked[0]["change"] <= xb["change"]


@pytest.mark.parametrize(
    "dependent, solve_at, field",
    [(["IByy"], 5.0, "dependent.IByy"), (["c"], 5.0, "dependent.c"), (["g"], 5.0, "dependent.g"),
     (["IRyy", "IRyy"], 5.0, "dependent"), (DEP, "sometimes", "solve_at"), (DEP, -1.0, "solve_at")],
)
def test_bad_requests_name_the_field(thesis_plant, dependent, solve_at, field):
    with pytest.raises(ParameterError) as err:
        solve_reference(thesis_plant, CHANGE, dependent, solve_at)
    assert err.value.field == field
