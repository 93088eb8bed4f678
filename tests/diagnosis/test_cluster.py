"""The diagnosis's fits as Dask tasks: same results, in order, progress per finished task, cancel."""

from __future__ import annotations

import pytest

from refbike.diagnosis.cluster import DaskRunner
from refbike.diagnosis.search import Cancelled, SerialRunner


def _task(setting, obs, a, b):
    return (setting, obs, a * b)


@pytest.fixture(scope="module")
def client():
    distributed = pytest.importorskip("distributed")
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=2, dashboard_address=None) as c:
        yield c


def test_dask_runner_gives_the_serial_results_in_order(client) -> None:
    tasks = [(i, i + 1) for i in range(7)]
    labels = [f"task {i}" for i in range(7)]
    seen: list[tuple[float, str]] = []
    serial = SerialRunner("S", "O").map(_task, tasks, labels, (0.0, 1.0))
    runner = DaskRunner(client, "S", "O", progress=lambda f, m: seen.append((f, m)))
    assert runner.map(_task, tasks, labels, (0.2, 0.6)) == serial == [("S", "O", i * (i + 1)) for i in range(7)]
    runner.close()
    fractions = [f for f, _ in seen]
    assert fractions == sorted(fractions) and fractions[-1] == pytest.approx(0.6) and len(seen) == 8


def test_dask_runner_cancels(client) -> None:
    runner = DaskRunner(client, "S", "O", cancelled=lambda: True)
    with pytest.raises(Cancelled):
        runner.map(_task, [(1, 2)], ["one"], (0.0, 1.0))


def test_submitted_task_runs_beside_a_map_with_the_serial_result(client) -> None:
    """A submitted task (the uncertainty null's fit) gives what it gives in-process, while a map runs."""
    serial = SerialRunner("S", "O")
    runner = DaskRunner(client, "S", "O")
    pending = runner.submit(_task, (6, 7))
    assert runner.map(_task, [(1, 2), (3, 4)], ["a", "b"], (0.0, 1.0)) == [("S", "O", 2), ("S", "O", 12)]
    assert pending.result() == serial.submit(_task, (6, 7)).result() == ("S", "O", 42)
    runner.close()


def test_serial_submit_runs_only_when_asked_and_never_when_cancelled() -> None:
    calls: list[int] = []

    def counted(setting, obs, a):
        calls.append(a)
        return a

    serial = SerialRunner("S", "O")
    dropped, kept = serial.submit(counted, (1,)), serial.submit(counted, (2,))
    dropped.cancel()
    assert calls == [] and kept.result() == 2 and kept.result() == 2 and calls == [2]


def test_setting_travels_without_its_memos(thesis_manifest) -> None:
    """What a worker receives: the plant and controllers, with empty memos (a copy made while a
    task fills them would otherwise break mid-way)."""
    cloudpickle = pytest.importorskip("cloudpickle")
    import pickle

    from refbike.diagnosis.report import setting_from_experiment
    from refbike.trials.manifest import load_experiment

    setting = setting_from_experiment(load_experiment(thesis_manifest))
    F, _ = setting.controllers["mm"].gains([2.0, 3.0])
    setting.weave_seeds["seen"] = {2.0: complex(-2, 7)}
    copy = pickle.loads(cloudpickle.dumps(setting))
    assert copy.weave_seeds == {} and copy.controllers["mm"]._cache == {}
    assert copy.nominal.values == setting.nominal.values
    assert (copy.controllers["mm"].gains([2.0, 3.0])[0] == F).all()
