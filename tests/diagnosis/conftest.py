"""Fixtures for the diagnosis tests."""

from __future__ import annotations

import pytest

from refbike.dynamics.controllers import THESIS_SIL, ModelMatching, SilController, SilOnly
from refbike.dynamics.matching import solve_reference
from refbike.dynamics.parameters import ParameterSet


@pytest.fixture(scope="session")
def sil() -> SilController:
    return THESIS_SIL


@pytest.fixture(scope="session")
def sil_only(sil: SilController) -> SilOnly:
    return SilOnly(sil)


@pytest.fixture(scope="session")
def matching(thesis_plant: ParameterSet, sil: SilController) -> ModelMatching:
    ref = solve_reference(thesis_plant, {"c": 0.0763}, ["IRyy", "IBxx", "IBxz", "IFyy", "zB"], "each_speed")
    return ModelMatching(thesis_plant, ref, sil)
