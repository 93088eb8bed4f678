"""Jobs against hostile input and dying workers (issue 14, items 2, 3, 6 and 11)."""

from __future__ import annotations

import glob
import os
import signal
import tempfile
import time
from collections.abc import Iterator

import pytest
from sqlalchemy import func, select
from test_jobs_main import worker_process

from device_bridge.simbike.testing import running_simbike
from refbike.service.job_queue import temp_prefix
from refbike.store.models import Analysis, Job
from svc_support import BENCHMARK_DOC, Env, poll_job, teensy_log


def _count(env: Env, model) -> int:
    with env.sessions()() as db:
        return db.scalar(select(func.count()).select_from(model))


def _nested(depth: int) -> dict:
    value: dict = {"leaf": 1}
    for _ in range(depth):
        value = {"x": value}
    return value


def _trial(env: Env, seed: int) -> int:
    r = env.client.post("/api/trials", files={"file": (f"t{seed}.log", teensy_log(seed))},
                        data={"kind": "impulse", "controller": "sil", "speed_mps": "3"}, headers=env.h("reviewer"))
    assert r.status_code == 201, r.text
    return r.json()["id"]


# --- item 2: the cluster comes from the settings; every option a bounded, known key ------------------
@pytest.mark.parametrize("options, key", [
    ({"scheduler": "tcp://203.0.113.9:8786"}, "scheduler"),
    ({"n_workers": 500}, "n_workers"),
    ({"sobol_n": 10**9}, "sobol_n"),
    ({"tolerance": {"eigenvalue_error": 0.2, "bogus": 1}}, "tolerance.bogus"),
])
def test_a_study_names_no_cluster_and_no_unbounded_number(env: Env, options: dict, key: str) -> None:
    c, h = env.client, env.h("designer")
    bid = c.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=h).json()["id"]
    before = _count(env, Job)
    r = c.post("/api/jobs", json={"kind": "match_sensitivity", "params": {"bicycle_id": bid, "options": options}}, headers=h)
    assert r.status_code == 422, r.text
    assert r.json()["field"].endswith(f"params.options.{key}")
    assert _count(env, Job) == before


# --- item 3: no free-form params stored; a stored row never breaks a listing -------------------------
def test_deeply_nested_analysis_params_are_refused_and_leave_no_row(env: Env) -> None:
    tid = _trial(env, 1)
    jobs, analyses = _count(env, Job), _count(env, Analysis)
    r = env.client.post(f"/api/trials/{tid}/analyses", json={"params": _nested(500)}, headers=env.h("reviewer"))
    assert r.status_code == 422 and r.json()["field"].startswith("params")
    assert (_count(env, Job), _count(env, Analysis)) == (jobs, analyses)
    assert env.client.get("/api/jobs", headers=env.h("viewer")).status_code == 200
    assert env.client.get(f"/api/trials/{tid}/analyses", headers=env.h("viewer")).status_code == 200


def test_a_stored_row_nested_too_deeply_does_not_break_the_listings(env: Env) -> None:
    tid = _trial(env, 2)
    with env.sessions()() as db:  # as rows stored before the schemas bounded them
        job = Job(kind="analysis", params=_nested(500), status="failed", progress=0.0)
        db.add(job)
        db.flush()
        db.add(Analysis(trial_id=tid, job_id=job.id, params=_nested(500)))
        db.commit()
    for url in ("/api/jobs", f"/api/trials/{tid}/analyses"):
        r = env.client.get(url, headers=env.h("viewer"))
        assert r.status_code == 200, (url, r.text[:200])


# --- item 11: an analysis is of the trial in its path ----------------------------------------------
def test_an_analysis_cannot_name_another_trial(env: Env) -> None:
    mine, other = _trial(env, 3), _trial(env, 4)
    analyses = _count(env, Analysis)
    r = env.client.post(f"/api/trials/{mine}/analyses", json={"params": {"trial_id": other}}, headers=env.h("reviewer"))
    assert r.status_code == 422 and r.json()["field"] == "params.trial_id"
    assert _count(env, Analysis) == analyses
    ok = env.client.post(f"/api/trials/{mine}/analyses", json={"params": {"method": "thesis"}}, headers=env.h("reviewer"))
    assert ok.status_code == 202 and ok.json()["job"]["params"] == {"trial_id": mine, "method": "thesis"}


# --- item 6: a worker killed mid-job --------------------------------------------------------------
@pytest.fixture(scope="module")  # one bike for the module's backends; each test registers its own device
def simbike() -> Iterator[str]:
    with running_simbike() as url:
        yield url


def _recording_started(env: Env, job_id: int, timeout: float = 60) -> dict:
    def started(job: dict) -> bool:
        assert job["status"] in ("queued", "running"), job
        return job["status"] == "running" and (job.get("result") or {}).get("rows", 0) > 0

    return poll_job(env, job_id, started, timeout=timeout, interval=0.1)


def _partial_files(env: Env, job_id: int) -> list[str]:
    return glob.glob(f"{tempfile.gettempdir()}/{temp_prefix(job_id, env.sessions())}*")


@pytest.mark.own_database  # the worker processes must see the queued jobs
def test_a_killed_worker_s_jobs_are_failed_or_cancelled_and_free_the_device(env: Env, simbike: str) -> None:
    c, h = env.client, env.h("reviewer")
    dev = c.post("/api/devices", json={"name": "bike", "serial_url": simbike}, headers=env.h("designer")).json()["id"]
    body = {"kind": "impulse", "controller": "sil", "speed_mps": 4.0}  # no duration: records until stopped
    lease = {"REFBIKE_JOBS_LEASE_SECONDS": "1.5"}

    first = c.post(f"/api/devices/{dev}/recordings", json=body, headers=h).json()["id"]
    with worker_process(env, **lease) as w1:
        _recording_started(env, first)
        assert _partial_files(env, first), "the recording writes its partial file in a temporary folder"
        os.kill(w1.pid, signal.SIGKILL)
        w1.wait(10)
    assert c.post(f"/api/devices/{dev}/recordings", json=body, headers=h).status_code == 409  # the lease still holds

    with worker_process(env, **lease) as w2:  # a new worker releases the dead one's job at start-up
        failed = poll_job(env, first, {"failed", "succeeded", "cancelled"}, timeout=60)
        assert failed["status"] == "failed" and "worker stopped" in failed["message"]
        assert not _partial_files(env, first)
        second = c.post(f"/api/devices/{dev}/recordings", json=body, headers=h)
        assert second.status_code == 202, second.text  # the device is free
        _recording_started(env, second.json()["id"])
        os.kill(w2.pid, signal.SIGKILL)
        w2.wait(10)
    time.sleep(2.0)  # past the lease, no worker alive: the service itself releases it on cancel
    r = c.post(f"/api/jobs/{second.json()['id']}/cancel", headers=h)
    assert r.status_code == 200 and r.json()["status"] == "cancelled"
    assert not _partial_files(env, second.json()["id"])
    assert c.post(f"/api/devices/{dev}/recordings", json=body, headers=h).status_code == 202
