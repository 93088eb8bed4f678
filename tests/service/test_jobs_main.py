"""``python -m refbike.service.jobs`` as its own process runs the jobs the service queues (as under compose)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

from svc_support import BENCHMARK_DOC, Env, poll_job


@contextmanager
def worker_process(env: Env, **settings: str) -> Iterator[subprocess.Popen]:
    """A job worker process against the test database; stopped (SIGTERM, then killed) on exit."""
    environ = {**os.environ, "REFBIKE_DATABASE_URL": env.settings.sqlalchemy_url, "REFBIKE_JOBS_POLL_SECONDS": "0.1",
               "REFBIKE_LOG_LEVEL": "warning", **settings}
    environ.pop("DATABASE_URL", None)
    proc = subprocess.Popen([sys.executable, "-m", "refbike.service.jobs"], env=environ,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()


@pytest.mark.own_database  # the worker process must see the queued job
def test_the_worker_process_runs_a_job_submitted_through_the_api(env: Env) -> None:
    assert env.settings.jobs_in_process is False  # only the separate process can run it
    c, h = env.client, env.h("designer")
    bid = c.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=h).json()["id"]
    job = c.post("/api/jobs", json={"kind": "sensitivity", "params": {"bicycle_id": bid, "speeds": [3.0]}}, headers=h).json()
    with worker_process(env) as proc:
        done = poll_job(env, job["id"], {"succeeded", "failed", "cancelled"}, timeout=90, interval=0.1)
        assert proc.poll() is None, "the worker process exited"
    assert done["status"] == "succeeded", done
    assert set(done["result"]["sensitivity"]) >= {"mB", "IBxx", "c", "w"}
