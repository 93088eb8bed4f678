"""Fixtures for the diagnosis tests."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from refbike.diagnosis.blind import BlindResult, blind_case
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


@pytest.fixture(scope="session")
def blind_result(thesis_plant: ParameterSet) -> Callable[[str, int], BlindResult]:
    """``blind_case(name, seed, thesis_plant)``, each case diagnosed once per session (per xdist worker)."""
    done: dict[tuple[str, int], BlindResult] = {}

    def run(name: str, seed: int) -> BlindResult:
        if (name, seed) not in done:
            done[name, seed] = blind_case(name, seed, thesis_plant)
        return done[name, seed]

    return run
