"""Physical feasibility and the nearest feasible matchable reference."""

import pytest

from refbike.dynamics.errors import FeasibilityError
from refbike.dynamics.feasibility import check_feasibility, feasibility_margins, nearest_feasible
from refbike.dynamics.matching import matching_residual, solve_reference

DEP = ["IRyy", "IBxx", "IBxz", "IFyy", "zB"]


def test_measured_plant_and_benchmark_are_feasible(thesis_plant, benchmark):
    assert check_feasibility(thesis_plant).feasible
    assert check_feasibility(benchmark).feasible


def test_thesis_reference_front_wheel_is_flagged(thesis_plant):
    ref = solve_reference(thesis_plant, {"c": 0.0763}, DEP, 5.0).reference()
    report = check_feasibility(ref)
    assert not report.feasible
    names = [v.constraint for v in report.violations]
    assert "planar_wheel.front_wheel" in names
    assert any("IFyy" in m for m in report.messages())


@pytest.mark.parametrize(
    "change, constraint",
    [({"mF": -1.0}, "mass_positive.front_wheel"), ({"IBxz": 6.0}, "inertia_positive.rear_frame"),
     ({"IFyy": 5.0}, "wheel_inertia_bound.front_wheel"), ({"zH": 0.1}, "com_above_ground.front_assembly"),
     ({"IRyy": 0.3}, "triangle.rear_wheel"), ({"IByy": 30.0}, "triangle.rear_frame")],
)
def test_each_constraint_can_fail(benchmark, change, constraint):
    report = check_feasibility(benchmark.with_values(change))
    assert constraint in [v.constraint for v in report.violations]


def test_planar_tolerance_is_configurable(benchmark):
    slightly = benchmark.with_values({"IFyy": 0.9 * 2 * 0.1405})
    assert check_feasibility(slightly, planar_tolerance=0.25).feasible
    assert not check_feasibility(slightly, planar_tolerance=0.05).feasible


def test_nearest_feasible_names_the_constraint(thesis_plant):
    with pytest.raises(FeasibilityError) as err:
        nearest_feasible(thesis_plant, {"c": 0.0763}, DEP, 5.0)
    assert err.value.constraint == "planar_wheel.front_wheel"


def test_nearest_feasible_with_more_freedom(thesis_plant):
    free = ["IFxx", "IRxx", "mF", "rF"]
    ref = nearest_feasible(thesis_plant, {"c": 0.0763}, DEP, 5.0, free=free)
    values = ref.reference().values
    assert check_feasibility(values).feasible
    assert min(feasibility_margins(values).values()) >= 0
    assert abs(matching_residual(thesis_plant, values, [5.0])).max() < 1e-6
