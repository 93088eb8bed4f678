"""The safety gate before a push: stability, gain limits, torque after a standard perturbation."""

import numpy as np
import pytest

from refbike.dynamics.closed_loop import reference_loop
from refbike.dynamics.controllers import THESIS_SIL, ModelMatching
from refbike.dynamics.gain_table import GainSchedule, build_gain_table
from refbike.dynamics.matching import solve_reference
from refbike.dynamics.safety import SafetyLimits, check_gain_table

SIL = THESIS_SIL


@pytest.fixture(scope="module")
def design(thesis_plant):
    ref = solve_reference(thesis_plant, {"c": 0.0763}, ["IRyy", "IBxx", "IBxz", "IFyy", "zB"], "each_speed")
    table = build_gain_table(thesis_plant, ModelMatching(thesis_plant, ref, SIL))
    return ref, table


def test_thesis_table_passes(thesis_plant, design):
    ref, table = design
    report = check_gain_table(thesis_plant, table, reference_loop(ref, SIL))
    assert report.passed, report.failures()
    assert {c.name for c in report.checks} == {"gain_limits", "stability", "perturbation_torque"}


def test_destabilising_table_is_refused(thesis_plant, design):
    ref, table = design
    F = table.F_total.copy()
    F[:, 2] -= 30.0  # steer out of the lean: positive feedback on lean rate
    bad = GainSchedule(table.speeds, F, table.G)
    report = check_gain_table(thesis_plant, bad, reference_loop(ref, SIL))
    assert not report.passed
    assert any(f.startswith("stability") for f in report.failures())


def test_limits_are_configurable(thesis_plant, design):
    ref, table = design
    tight = SafetyLimits(max_feedback=(0.1, 0.1, 0.1, 0.1), motor_torque=0.01)
    report = check_gain_table(thesis_plant, table, reference_loop(ref, SIL), tight)
    failed = {c.name for c in report.checks if not c.passed}
    assert failed == {"gain_limits", "perturbation_torque"}


def test_non_finite_table_is_refused(thesis_plant, design):
    ref, table = design
    F = table.F_total.copy()
    F[0, 0] = np.nan
    report = check_gain_table(thesis_plant, GainSchedule(table.speeds, F, table.G), reference_loop(ref, SIL))
    assert not report.passed and "non-finite" in report.failures()[0]
