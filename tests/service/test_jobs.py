"""Background jobs: status, progress, cancel (queued and running), failures, one run per job."""

from __future__ import annotations

import collections
import threading
import time

import pytest
from pydantic import BaseModel, ConfigDict

from refbike.service import job_queue
from refbike.service.job_params import JOB_PARAMS
from refbike.service.job_queue import JOB_KIND_NAMES, submit_job
from refbike.service.jobs import JOB_KINDS, JobContext, JobFailed, Worker, run_one
from svc_support import BENCHMARK_DOC, Env, make_env, poll_job

_runs: collections.Counter = collections.Counter()
_lock = threading.Lock()


def _count(ctx: JobContext) -> dict:
    with _lock:
        _runs[(ctx.params["tag"], ctx.params["n"])] += 1
    return {"n": ctx.params["n"]}


def _wait(ctx: JobContext) -> None:
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        ctx.progress(0.5, "waiting to be cancelled")
        time.sleep(0.02)
    raise JobFailed("was never cancelled")


def _fail(ctx: JobContext) -> None:
    raise JobFailed("speeds must be positive", "speeds")


class _CountParams(BaseModel):
    model_config = ConfigDict(extra="forbid")
    tag: int
    n: int


class _NoParams(BaseModel):
    model_config = ConfigDict(extra="forbid")


@pytest.fixture(autouse=True)
def _test_kinds(monkeypatch: pytest.MonkeyPatch) -> None:
    """The kinds these tests run, added to the registry (and the queue's names) for one test."""
    for name, fn, schema in (("test_count", _count, _CountParams), ("test_wait", _wait, _NoParams), ("test_fail", _fail, _NoParams)):
        monkeypatch.setitem(JOB_KINDS, name, fn)
        monkeypatch.setitem(JOB_PARAMS, name, schema)
    monkeypatch.setattr(job_queue, "JOB_KIND_NAMES", JOB_KIND_NAMES | {"test_count", "test_wait", "test_fail"})


def test_sensitivity_job_runs_with_progress_and_result(env: Env) -> None:
    c, h = env.client, env.h("designer")
    bid = c.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=h).json()["id"]
    job = c.post("/api/jobs", json={"kind": "sensitivity", "params": {"bicycle_id": bid, "speeds": [4.0, 5.0]}}, headers=h).json()
    assert job["status"] == "queued" and job["progress"] == 0
    assert run_one(env.sessions()) == job["id"]
    done = c.get(f"/api/jobs/{job['id']}", headers=h).json()
    assert done["status"] == "succeeded" and done["progress"] == 1.0 and done["finished_at"]
    result = done["result"]
    eig = c.get(f"/api/bicycles/{bid}/eigenvalues", params={"speeds": "4,5"}, headers=h).json()
    assert sum(result["weave"], []) == pytest.approx(sum(eig["modes"]["weave"], []), abs=1e-9)
    assert set(result["sensitivity"]) >= {"mB", "IBxx", "c", "w"}
    # against a direct central difference with a 10x larger step: c * d(weave)/dc at 5 m/s
    from refbike.dynamics.modes import eigen_sweep
    from refbike.dynamics.parameters import parameter_set_from_dict

    def weave(c_value: float) -> complex:
        doc = {"parameters": {**BENCHMARK_DOC["parameters"], "c": c_value}}
        return eigen_sweep(parameter_set_from_dict(doc), [5.0], critical_speeds=False).modes["weave"][0]

    c0, step = 0.08, 0.08e-2
    expected = (weave(c0 + step) - weave(c0 - step)) / (2 * step) * c0
    got = complex(result["sensitivity"]["c"]["d_real"][1], result["sensitivity"]["c"]["d_imag"][1])
    assert abs(got - expected) < 1e-3 * abs(expected)


def test_cancel_a_queued_job(env: Env) -> None:
    c, h = env.client, env.h("designer")
    bid = c.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=h).json()["id"]
    job = c.post("/api/jobs", json={"kind": "sensitivity", "params": {"bicycle_id": bid}}, headers=h).json()
    r = c.post(f"/api/jobs/{job['id']}/cancel", headers=h)
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    assert run_one(env.sessions()) is None  # nothing left to run
    again = c.post(f"/api/jobs/{job['id']}/cancel", headers=h)
    assert again.status_code == 409


@pytest.mark.own_database  # a worker thread runs beside the requests
def test_cancel_a_running_job(env: Env) -> None:
    with env.sessions()() as db:
        job = submit_job(db, "test_wait", {}, env.user_ids["designer"])
        db.commit()
        job_id = job.id
    worker = Worker(env.sessions(), threads=1, poll_seconds=0.02)
    worker.start()
    try:
        poll_job(env, job_id, {"running"}, timeout=30)
        r = env.client.post(f"/api/jobs/{job_id}/cancel", headers=env.h("designer"))
        assert r.status_code == 200 and r.json()["cancel_requested"] is True
        done = poll_job(env, job_id, {"cancelled", "failed", "succeeded"}, timeout=30)
        assert done["status"] == "cancelled" and done["progress"] == 0.5
    finally:
        worker.stop()


def test_failure_is_recorded_with_its_field(env: Env) -> None:
    with env.sessions()() as db:
        job = submit_job(db, "test_fail", {}, None)
        db.commit()
    run_one(env.sessions())
    done = env.client.get(f"/api/jobs/{job.id}", headers=env.h("viewer")).json()
    assert done["status"] == "failed" and done["error"] == {"detail": "speeds must be positive", "field": "speeds"}


def test_unknown_kind_is_refused(env: Env) -> None:
    r = env.client.post("/api/jobs", json={"kind": "nope", "params": {"bicycle_id": 1}}, headers=env.h("designer"))
    assert r.status_code == 422 and r.json()["field"] == "kind"


@pytest.mark.own_database  # a worker thread runs beside the requests
def test_concurrent_workers_run_each_job_once(env: Env) -> None:
    tag = id(env)
    with env.sessions()() as db:
        for n in range(24):
            submit_job(db, "test_count", {"tag": tag, "n": n}, None)
        db.commit()

    def drain() -> None:
        while run_one(env.sessions(), threading.current_thread().name) is not None:
            pass

    threads = [threading.Thread(target=drain, name=f"w{i}") for i in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert {k[1]: v for k, v in _runs.items() if k[0] == tag} == {n: 1 for n in range(24)}
    jobs = env.client.get("/api/jobs", params={"status": "succeeded"}, headers=env.h("viewer")).json()
    assert len([j for j in jobs if j["kind"] == "test_count"]) == 24


def test_in_process_worker_runs_jobs_of_the_app(migrated_url: str) -> None:
    for env in make_env(migrated_url, jobs_in_process=True):
        c, h = env.client, env.h("designer")
        bid = c.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=h).json()["id"]
        job = c.post("/api/jobs", json={"kind": "sensitivity", "params": {"bicycle_id": bid, "speeds": [3.0]}}, headers=h).json()
        assert poll_job(env, job["id"], {"succeeded", "failed"}, timeout=30)["status"] == "succeeded"


def test_registered_kinds() -> None:
    assert {"sensitivity", "push", "analysis", "diagnosis", "record", "match_sensitivity"} <= set(JOB_KINDS)


def test_the_registry_runs_every_kind_the_queue_accepts() -> None:
    test_kinds = {"test_count", "test_wait", "test_fail"}  # added by the fixture
    assert set(JOB_KINDS) - test_kinds == JOB_KIND_NAMES


SHARED = __import__("pathlib").Path(__file__).resolve().parents[3] / "shared" / "data" / "sbw-thesis-2024"


def _upload_real(env: Env, names: list[str]) -> list[int]:
    ids = []
    for name in names:
        path = next(SHARED.glob(f"*/{name}"))
        ids.append(env.client.post("/api/trials", files={"file": (path.name, path.read_bytes())}, headers=env.h("reviewer")).json()["id"])
    return ids


@pytest.mark.skipif(not SHARED.exists(), reason="shared/data/sbw-thesis-2024 is not present")
def test_analysis_job_fits_the_weave_of_a_stored_trial(env: Env) -> None:
    (tid,) = _upload_real(env, ["eigen_mm_sil6.5n2_10.8kph.log"])
    a = env.client.post(f"/api/trials/{tid}/analyses", json={}, headers=env.h("reviewer")).json()
    run_one(env.sessions())
    job = env.client.get(f"/api/analyses/{a['id']}", headers=env.h("viewer")).json()["job"]
    assert job["status"] == "succeeded", job
    fits = [w for w in job["result"]["weave"] if w["accepted"]]
    sigma = sum(w["sigma"] for w in fits) / len(fits)
    omega = sum(w["omega"] for w in fits) / len(fits)
    # the thesis's own fits at 3 m/s, controller on: about -2.23 / 7.32 (domain brief section 4)
    assert sigma == pytest.approx(-2.23, abs=0.4) and omega == pytest.approx(7.32, abs=0.5)


@pytest.mark.slow
@pytest.mark.skipif(not SHARED.exists(), reason="shared/data/sbw-thesis-2024 is not present")
def test_diagnosis_run_produces_the_contract_report(tmp_path) -> None:
    from refbike.service.demo import thesis_plant_document
    from refbike.service.migrate import upgrade

    url = f"sqlite:///{tmp_path / 'diag.db'}"
    upgrade(url)
    for env in make_env(url):
        c, h = env.client, env.h("designer")
        bid = c.post("/api/bicycles", json={"document": thesis_plant_document()}, headers=h).json()["id"]
        design = c.post("/api/designs", json={"name": "thesis", "bicycle_id": bid, "changes": {"c": 0.0763},
                                              "dependent": ["IRyy", "IBxx", "IBxz", "IFyy", "zB"], "solve_at": "each_speed"},
                        headers=h).json()
        ids = _upload_real(env, ["eigen_normal_sil6.5n2_10.8kph.log", "eigen_normal_sil6.5n2_14.4kph.log",
                                 "eigen_mm_sil6.5n2_10.8kph.log", "eigen_mm_sil6.5n2_14.4kph.log"])
        run = c.post("/api/diagnosis-runs", json={"trial_ids": ids, "design_id": design["id"]}, headers=env.h("reviewer")).json()
        run_one(env.sessions())
        job = c.get(f"/api/diagnosis-runs/{run['id']}", headers=h).json()["job"]
        assert job["status"] == "succeeded", job["error"]
        report = job["result"]
        assert report["verdict"] in ("explained", "ambiguous", "no_significant_mismatch", "within_parameter_uncertainty")
        assert {"mismatch", "ranking", "fit"} <= set(report)


@pytest.mark.slow
def test_match_sensitivity_study_runs_as_a_job(tmp_path) -> None:
    from refbike.service.demo import thesis_plant_document
    from refbike.service.migrate import upgrade

    url = f"sqlite:///{tmp_path / 'study.db'}"
    upgrade(url)
    for env in make_env(url, dask_workers=1):
        c, h = env.client, env.h("designer")
        bid = c.post("/api/bicycles", json={"document": thesis_plant_document()}, headers=h).json()["id"]
        options = {"studies": ["oat"], "oat_points": 3, "names": ["IBxx", "mB"]}
        job = c.post("/api/jobs", json={"kind": "match_sensitivity", "params": {"bicycle_id": bid, "options": options}}, headers=h).json()
        bad = c.post("/api/jobs", json={"kind": "match_sensitivity", "params": {"bicycle_id": bid, "options": {"oat_points": 0}}},
                     headers=h)
        assert bad.status_code == 422 and bad.json()["field"].endswith("params.options.oat_points")  # refused before it is queued
        run_one(env.sessions(), settings=env.settings)
        done = c.get(f"/api/jobs/{job['id']}", headers=h).json()
        assert done["status"] == "succeeded", done["error"]
        assert done["result"]["setup"]["names"] == ["IBxx", "mB"] and "oat" in done["result"]
        assert done["result"]["cluster"]["local"] is True and done["result"]["cluster"]["workers"] == 1
