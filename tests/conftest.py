"""Fixtures shared by every test package, and how pytest-xdist shares the tests out.

Under ``-n N --dist loadgroup`` (``make test``) a module's tests stay on one worker, so module
fixtures (a compiled firmware library, a Dask cluster, a seeded database world) are built once;
the browser tests share one worker (one server, one Chromium); tests marked ``slow`` go out one
by one, so the long diagnoses of one module run side by side.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from refbike.dynamics.parameters import ParameterSet, load_parameter_set

PROJECT_ROOT = Path(__file__).resolve().parents[1]
SHARED = PROJECT_ROOT.parent / "shared"
THESIS_DATA = SHARED / "data" / "sbw-thesis-2024"

#: Meijaard et al. (2007) benchmark bicycle
BENCHMARK_VALUES = dict(
    w=1.02, c=0.08, lam=math.pi / 10, g=9.81, rR=0.3, mR=2.0, IRxx=0.0603, IRyy=0.12,
    xB=0.3, zB=-0.9, mB=85.0, IBxx=9.2, IBxz=2.4, IByy=11.0, IBzz=2.8,
    xH=0.9, zH=-0.7, mH=4.0, IHxx=0.05892, IHxz=-0.00756, IHyy=0.06, IHzz=0.00708,
    rF=0.35, mF=3.0, IFxx=0.1405, IFyy=0.28,
)


@pytest.hookimpl(tryfirst=True)  # before xdist's own hook reads the groups
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not getattr(config.option, "loadgroup", False):  # set on each xdist worker for --dist loadgroup
        return
    browser_dir = PROJECT_ROOT / "tests" / "browser"
    for item in items:
        if item.get_closest_marker("xdist_group"):
            continue
        if browser_dir in item.path.parents:
            item.add_marker(pytest.mark.xdist_group("browser"))
        elif not item.get_closest_marker("slow"):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::", 1)[0]))


@pytest.fixture(scope="session")
def benchmark() -> ParameterSet:
    return ParameterSet(values=BENCHMARK_VALUES, name="Meijaard 2007 benchmark")


@pytest.fixture(scope="session")
def thesis_plant() -> ParameterSet:
    path = THESIS_DATA / "plant.json"
    if not path.exists():
        pytest.skip(f"shared data not found at {path}")
    return load_parameter_set(path)


@pytest.fixture(scope="session")
def thesis_manifest() -> Path:
    path = THESIS_DATA / "experiment.json"
    if not path.exists():
        pytest.skip(f"shared data not found at {path}")
    return path


@pytest.fixture(scope="session")
def thesis_data_plant() -> Path:
    path = THESIS_DATA / "plant.json"
    if not path.exists():
        pytest.skip(f"shared data not found at {path}")
    return path
