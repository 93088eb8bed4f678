"""Fixtures shared by every test package, and how pytest-xdist shares the tests out.

Under ``-n N --dist loadgroup`` (``make test``) a module's tests stay on one worker, so module
fixtures (a compiled firmware library, a Dask cluster, a seeded database world, a browser
module's uploads) are built once; tests marked ``slow`` go out one by one, so the long diagnoses
of one module run side by side. Session fixtures (the demo server and Chromium of the browser
tests, the migrated databases) are built once per worker that needs them.

The groups are handed out longest first (``--no-loadscope-reorder`` keeps this order): each
idle worker takes the next, so the last to start are short and the workers finish together. A
group's length is the sum of its tests' durations in the last run (the pytest cache,
``.pytest_cache``), else in ``tests/durations.json`` (a quiet run's, committed: a fresh clone, as in
CI, orders by it; ``make durations`` rewrites it from the cache); a test timed in neither counts
``slow`` > browser > other (``_UNTIMED_S``).
"""

from __future__ import annotations

import json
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


#: pytest cache key of the last run's durations (setup + call + teardown, s, by test id)
_DURATIONS_KEY = "refbike/durations"
#: the committed durations, for a checkout without a cache (tests ordered by them only)
_COMMITTED_DURATIONS = Path(__file__).with_name("durations.json")
#: a test not in the cache: slow, browser, any other (s)
_UNTIMED_S = {"slow": 30.0, "browser": 8.0, "other": 0.3}


def _group(item: pytest.Item) -> str | None:
    """The item's xdist group as ``--dist loadgroup`` names it (several marks: joined), or None."""
    names = {str(m.args[0] if m.args else m.kwargs.get("name", "default")) for m in item.iter_markers("xdist_group")}
    return "_".join(sorted(names)) if names else None


def _plain(nodeid: str) -> str:
    """``nodeid`` without the ``@group`` suffix of a grouped test."""
    return nodeid[: nodeid.rfind("@")] if nodeid.rfind("@") > nodeid.rfind("]") else nodeid


def _untimed(item: pytest.Item) -> float:
    if item.get_closest_marker("slow"):
        return _UNTIMED_S["slow"]
    return _UNTIMED_S["browser" if item.get_closest_marker("browser") else "other"]


def _suffix_group(item: pytest.Item, group: str) -> None:
    """Give the item the id ``<nodeid>@<group>`` by which the loadgroup scheduler groups it.

    pytest-xdist 3.8 writes ``item._nodeid``, which pytest 9 no longer reads (its ids are
    structured, ``item._id``): every test then goes out alone and the groups are silently lost
    (pytest-dev/pytest-xdist#1386). Until a release fixes it, the id is set here, as that fix does.
    """
    if item.nodeid.endswith(f"@{group}"):
        return  # an xdist that sets it itself
    try:
        from _pytest.nodeid import NodeId
    except ImportError:  # pytest < 9: xdist's own suffix works
        return
    item._id = NodeId.parse(f"{item.nodeid}@{group}")


@pytest.hookimpl(tryfirst=True)  # before xdist's own hook reads the groups
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if not getattr(config.option, "loadgroup", False):  # set on each xdist worker for --dist loadgroup
        return
    for item in items:
        if not item.get_closest_marker("xdist_group") and not item.get_closest_marker("slow"):
            item.add_marker(pytest.mark.xdist_group(item.nodeid.split("::", 1)[0]))
    # longest group first; a group's tests keep their order (every worker sorts the same way)
    cache = getattr(config, "cache", None)  # None under -p no:cacheprovider
    last: dict[str, float] = cache.get(_DURATIONS_KEY, {}) if cache else {}
    if not last and _COMMITTED_DURATIONS.exists():
        last = json.loads(_COMMITTED_DURATIONS.read_text())
    unit = {item.nodeid: _group(item) or item.nodeid for item in items}
    length: dict[str, float] = {}
    for item in items:
        length[unit[item.nodeid]] = length.get(unit[item.nodeid], 0.0) + float(last.get(item.nodeid, _untimed(item)))
    position = {item.nodeid: i for i, item in enumerate(items)}
    items.sort(key=lambda item: (-length[unit[item.nodeid]], unit[item.nodeid], position[item.nodeid]))
    for item in items:
        group = _group(item)
        if group:
            _suffix_group(item, group)


_timed: dict[str, float] = {}
_ran: set[str] = set()


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    if getattr(report, "context", None) is not None:
        return  # a subtest's report: its time is inside the test's own call report
    nodeid = _plain(report.nodeid)
    _timed[nodeid] = _timed.get(nodeid, 0.0) + report.duration
    if report.when == "call":
        _ran.add(nodeid)


def pytest_sessionfinish(session: pytest.Session) -> None:
    config = session.config
    if hasattr(config, "workerinput") or getattr(config, "cache", None) is None or config.option.setupplan or config.option.setuponly:
        return  # only the controller (or a run without xdist) keeps the durations, of tests that ran
    if _ran:
        kept = config.cache.get(_DURATIONS_KEY, {})
        kept.update({nodeid: round(_timed[nodeid], 3) for nodeid in _ran})
        config.cache.set(_DURATIONS_KEY, kept)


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
