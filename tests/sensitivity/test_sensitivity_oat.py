"""The one-at-a-time study reproduces the thesis's findings (Figures 4-1 to 4-3), and precision."""

from __future__ import annotations

import numpy as np
import pytest

from refbike.dynamics.controllers import THESIS_SIL
from refbike.dynamics.parameters import ParameterSet
from refbike.sensitivity.metrics import evaluate, problem_from_values
from refbike.sensitivity.oat import oat_design, oat_result, ranking
from refbike.sensitivity.precision import allowed_deviation, precision_table

DEPENDENT = ["IRyy", "IBxx", "IBxz", "IFyy", "zB"]
REAR_FRAME_AND_FRONT_WHEEL = {"IBxx", "IBxz", "IBzz", "IFxx", "IFyy"}
GEOMETRY = {"w", "c", "lam", "rR", "rF", "xB", "zB", "xH", "zH"}


@pytest.fixture(scope="module")
def study(thesis_plant: ParameterSet):
    design = oat_design(thesis_plant, points=21)
    problem = problem_from_values(thesis_plant, {"c": 0.0763}, DEPENDENT, "each_speed", THESIS_SIL, design.names)
    return problem, design, oat_result(design, evaluate(problem, design.X))


def test_design_covers_each_uncertainty(study, thesis_plant: ParameterSet) -> None:
    _, design, _ = study
    assert "g" not in design.names and len(design.names) == len(thesis_plant.uncertainty)
    i = design.names.index("IHzz")
    assert design.deviations[i, 0] == pytest.approx(-0.00396) and design.deviations[i, -1] == pytest.approx(0.09604)
    assert design.deviations[i, design.points // 2] == 0.0


@pytest.mark.parametrize("metric", ["eigenvalue_error", "bode_error"])
def test_max_error_ranking_names_the_thesis_parameters(study, metric: str) -> None:
    """Figure 4-3: rear-frame and front-wheel inertias and IHzz spoil the match most."""
    _, _, result = study
    order = [e["name"] for e in ranking(result, metric, "max_error")]
    assert order[0] == "IHzz"
    assert REAR_FRAME_AND_FRONT_WHEEL <= set(order[:7]), order[:7]


def test_twenty_percent_ranking_is_led_by_geometry(study) -> None:
    """Figure 4-2: with 20 % errors, mostly geometric parameters lead."""
    _, _, result = study
    for metric in result.metrics:
        top = [e["name"] for e in ranking(result, metric, "error_20pct")[:6]]
        assert len(GEOMETRY.intersection(top)) >= 5, top


def test_slope_ranking_is_led_by_trail_and_front_wheel(study) -> None:
    """Figure 4-1: per unit change, the trail and the front wheel's inertia matter most."""
    _, _, result = study
    for metric in result.metrics:
        top = [e["name"] for e in ranking(result, metric, "slope")[:3]]
        assert "IFxx" in top and "c" in top, top


def test_errors_grow_with_the_deviation(study) -> None:
    _, design, result = study
    k0 = design.points // 2
    assert np.all(result.errors[:, k0] < 1e-9)
    # |error| is close to linear in |deviation| (Appendix B-1): monotone away from nominal
    assert np.all(np.diff(result.errors[:, k0:], axis=1) > -1e-9)
    assert np.all(np.diff(result.errors[:, : k0 + 1], axis=1) < 1e-9)


@pytest.mark.parametrize("name", ["IHzz", "IBxz", "c"])
def test_allowed_deviation_keeps_the_error_at_the_tolerance(study, thesis_plant: ParameterSet, name: str) -> None:
    problem, design, result = study
    tol = 0.1  # 1/s
    allowed = allowed_deviation(result, "eigenvalue_error", tol)[design.names.index(name)]
    assert 0 < allowed < max(thesis_plant.uncertainty[name])
    x0 = np.array([thesis_plant[n] for n in design.names])
    rows = []
    for factor in (1.0, -1.0, 1.5, -1.5):
        x = x0.copy()
        x[design.names.index(name)] += factor * allowed
        rows.append(x)
    err = evaluate(problem, np.array(rows))[:, 0]
    assert np.all(err[:2] <= tol * 1.05), err
    assert np.max(err[:2]) >= tol * 0.9, err  # the tighter side is at the tolerance
    assert np.max(err[2:]) > tol, err


def test_precision_table_flags_what_is_measured_too_coarsely(study) -> None:
    _, _, result = study
    table = precision_table(result, {"eigenvalue_error": 0.1, "bode_error": 0.5})
    first = table["parameters"][0]
    assert first["name"] == "IHzz" and first["eigenvalue_error"]["ok_alone"] is False
    for entry in table["parameters"]:
        for metric in ("eigenvalue_error", "bode_error"):
            e = entry[metric]
            assert e["budget"] is None or e["budget"] <= e["alone"]
    with pytest.raises(ValueError, match="unknown metric"):
        precision_table(result, {"weave": 0.1})
