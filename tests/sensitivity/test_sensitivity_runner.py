"""Sobol indices of the Ishigami function, and the Dask batch runner: order, progress, cancel, job.

One local cluster of two worker processes serves the module and is always shut down.
"""

from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
import pytest
from SALib.test_functions import Ishigami

from refbike.sensitivity import SensitivityOptionError, StudyCancelled, run_sensitivity_job
from refbike.sensitivity.runner import _batches, evaluate_in_batches, shared_client
from refbike.sensitivity.sobol import salib_problem, sobol_indices, sobol_samples

# analytic indices of Ishigami (a = 7, b = 0.1) on [-pi, pi]^3
_A, _B = 7.0, 0.1
_V = _A**2 / 8 + _B * math.pi**4 / 5 + _B**2 * math.pi**8 / 18 + 0.5
_V1 = 0.5 * (1 + _B * math.pi**4 / 5) ** 2
_V2 = _A**2 / 8
_V13 = _B**2 * math.pi**8 / 18 - _B**2 * math.pi**8 / 50
ISHIGAMI_S1 = np.array([_V1 / _V, _V2 / _V, 0.0])
ISHIGAMI_ST = np.array([(_V1 + _V13) / _V, _V2 / _V, _V13 / _V])
ISHIGAMI = {"num_vars": 3, "names": ["x1", "x2", "x3"], "bounds": [[-math.pi, math.pi]] * 3}


@pytest.fixture(scope="module")
def client():
    with shared_client(address=None, n_workers=2) as c:  # the jobs' cluster (open_client's, kept)
        c.wait_for_workers(2, timeout=30)
        yield c


def _stopped(client, timeout: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout
    while str(client.status) == "running" and time.monotonic() < deadline:
        time.sleep(0.05)
    return str(client.status) != "running"


def test_the_shared_cluster_is_kept_between_callers_and_shut_down_when_idle(client) -> None:
    with shared_client(None, 2) as again:  # a later job of the process: the same cluster, no start
        assert again is client
    with shared_client(None, 1, idle_s=0.05) as one:  # another size: a cluster of its own
        assert one is not client and one.submit(sum, [1, 2]).result() == 3
    assert _stopped(one)  # idle: shut down
    assert str(client.status) == "running"  # held by the fixture: kept
    with shared_client(None, 1, idle_s=0.05) as fresh:  # the next caller starts a new one
        assert fresh is not one and fresh.submit(sum, [3, 4]).result() == 7
    assert _stopped(fresh)


def _slow_rows(X: np.ndarray) -> np.ndarray:
    time.sleep(0.2)
    return X.sum(axis=1, keepdims=True)


def test_analytic_ishigami_values() -> None:
    np.testing.assert_allclose(ISHIGAMI_S1, [0.3139, 0.4424, 0.0], atol=1e-4)
    np.testing.assert_allclose(ISHIGAMI_ST, [0.5576, 0.4424, 0.2437], atol=1e-4)


def test_ishigami_indices_recovered_within_their_confidence_intervals(client) -> None:
    X = sobol_samples(ISHIGAMI, 2**12, seed=1)
    Y = evaluate_in_batches(Ishigami.evaluate, X, client, batch_size=5000)
    np.testing.assert_array_equal(Y, Ishigami.evaluate(X))  # batches come back in row order
    res = sobol_indices(ISHIGAMI, Y, num_resamples=200, conf_level=0.95, seed=1)
    # the intervals must be informative, not wide enough to contain anything
    assert np.all(res.S1_conf < 0.06) and np.all(res.ST_conf < 0.06)
    assert np.all(np.abs(res.S1 - ISHIGAMI_S1) <= res.S1_conf), (res.S1, res.S1_conf)
    assert np.all(np.abs(res.ST - ISHIGAMI_ST) <= res.ST_conf), (res.ST, res.ST_conf)


def test_salib_problem_uses_the_uncertainty_ranges(thesis_plant) -> None:
    problem = salib_problem(thesis_plant, ["IHzz", "c"])
    assert problem["bounds"][0] == pytest.approx([0.0, 0.1])
    assert problem["bounds"][1] == pytest.approx([0.0703, 0.0903])
    with pytest.raises(ValueError, match="power of two"):
        sobol_samples(problem, 100)


def test_sobol_samples_are_salibs_saltelli_matrix(thesis_plant) -> None:
    from SALib.sample import sobol as salib_sobol

    problem = salib_problem(thesis_plant)
    for n_base, seed in ((64, 0), (8, 5)):
        expected = salib_sobol.sample(dict(problem), n_base, calc_second_order=False, scramble=True, seed=seed)
        np.testing.assert_array_equal(sobol_samples(problem, n_base, seed), expected)


@pytest.mark.parametrize("n_rows, batch_size, slots", [(25600, 1600, 1), (25600, 1600, 2), (12800, 2000, 2), (483, 2000, 2), (40, 1, 2)])
def test_batches_cover_the_rows_in_a_multiple_of_the_slots(n_rows: int, batch_size: int, slots: int) -> None:
    parts = _batches(n_rows, batch_size, slots)
    assert parts[0].start == 0 and parts[-1].stop == n_rows and all(a.stop == b.start for a, b in zip(parts, parts[1:]))
    assert len(parts) % slots == 0 and len(parts) >= n_rows / batch_size
    sizes = np.array([p.stop - p.start for p in parts])
    if len(parts) >= 2 * slots and n_rows >= 10 * len(parts):
        # the last batches, which one worker may run alone, are the small ones
        assert np.all(np.diff(sizes) <= 0) and sizes[-1] <= 0.25 * sizes[0]
    else:
        assert sizes.max() - sizes.min() <= 1


def test_progress_reaches_the_end_of_its_span_in_order(client) -> None:
    X = np.arange(40.0).reshape(20, 2)
    seen: list[float] = []
    Y = evaluate_in_batches(_slow_rows, X, client, batch_size=3, progress=lambda f, m: seen.append(f), span=(0.2, 0.6))
    np.testing.assert_array_equal(Y[:, 0], X.sum(axis=1))
    assert len(seen) >= 2 and seen[-1] == pytest.approx(0.6)
    assert all(0.2 < f <= 0.6 for f in seen) and all(b >= a for a, b in zip(seen, seen[1:]))


def test_cancel_stops_the_study_and_frees_the_workers(client) -> None:
    X = np.zeros((40, 1))
    stop = threading.Event()
    threading.Timer(0.3, stop.set).start()
    t0 = time.perf_counter()
    with pytest.raises(StudyCancelled):
        evaluate_in_batches(_slow_rows, X, client, batch_size=1, cancelled=stop.is_set, poll_seconds=0.05)
    assert time.perf_counter() - t0 < 2.0  # 40 batches of 0.2 s on 2 workers would take 4 s
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and any(client.processing().values()):
        time.sleep(0.05)
    assert not any(client.processing().values())


def test_a_failing_progress_callback_aborts_and_cancels(client) -> None:
    class Abort(Exception):
        pass

    def progress(fraction: float, message: str) -> None:
        raise Abort()

    with pytest.raises(Abort):
        evaluate_in_batches(_slow_rows, np.zeros((20, 1)), client, batch_size=1, progress=progress)


def _failing_rows(X: np.ndarray) -> np.ndarray:
    if X[0, 0] >= 10:
        raise ArithmeticError(f"row {X[0, 0]:g}")
    return X


def test_a_worker_error_reaches_the_caller(client) -> None:
    with pytest.raises(ArithmeticError, match="row 1"):
        evaluate_in_batches(_failing_rows, np.arange(20.0).reshape(20, 1), client, batch_size=5)


def test_job_runs_both_studies_on_a_configured_scheduler(client, thesis_plant) -> None:
    doc = thesis_plant.to_dict()
    messages: list[tuple[float, str]] = []
    options = {"sobol_n": 64, "num_resamples": 50, "oat_points": 5, "batch_size": 400}
    result = run_sensitivity_job(doc, options, lambda f, m: messages.append((f, m)), lambda: False,
                                 scheduler=client.scheduler.address)
    json.dumps(result, allow_nan=False)
    assert result["cluster"]["local"] is False and result["cluster"]["workers"] == 2
    assert messages[-1] == (1.0, "done")
    assert result["oat"]["ranking"]["eigenvalue_error"][0]["name"] == "IHzz"
    sob = result["sobol"]["eigenvalue_error"]["parameters"]
    assert len(sob) == len(thesis_plant.uncertainty) and sob[0]["name"] == "IHzz"
    assert result["sobol"]["n_samples"] == 64 * (len(thesis_plant.uncertainty) + 2)
    assert 0 <= result["sobol"]["distribution"]["bode_error"]["fraction_within"] <= 1
    assert result["precision"]["parameters"][0]["name"] == "IHzz"


def test_job_cancelled_before_work(client, thesis_plant) -> None:
    with pytest.raises(StudyCancelled):
        run_sensitivity_job(thesis_plant.to_dict(), {}, lambda f, m: None, lambda: True, scheduler=client.scheduler.address)


@pytest.mark.parametrize(
    "options, field",
    [({"sobol_n": 100}, None), ({"bogus": 1}, "bogus"), ({"scheduler": "tcp://elsewhere:8786"}, "scheduler"), ({"studies": ["mcmc"]}, "studies"), ({"dependent": ["IRyy", "c"]}, "dependent.c")],
)
def test_job_refuses_bad_options(thesis_plant, options: dict, field: str | None) -> None:
    with pytest.raises(SensitivityOptionError) as info:
        run_sensitivity_job(thesis_plant.to_dict(), options, lambda f, m: None, lambda: False)
    assert info.value.field == field
