"""Worker threads that claim queued jobs and run them with the code of the registry.

The web process runs worker threads itself by default (``REFBIKE_JOBS_IN_PROCESS``); a separate
worker runs ``python -m refbike.service.jobs`` against the same database. Claiming is a conditional
UPDATE (``status='queued'`` -> ``'running'``), so several workers never run one job twice. A job
reports progress through :meth:`JobContext.progress`, which is also where a cancel request is seen.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
from collections.abc import Mapping
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session, sessionmaker

from refbike.service.errors import ServiceError
from refbike.service.job_queue import wakeup
from refbike.service.jobs.context import JobCancelled, JobContext, JobFailed, JobFunction
from refbike.service.jobs.registry import JOB_KINDS
from refbike.store.models import Job, utcnow
from refbike.store.repositories import NotFound

__all__ = ["run_one", "Worker"]

log = logging.getLogger("refbike.jobs")


def _claim(sessions: sessionmaker[Session], worker: str) -> Job | None:
    with sessions() as db:
        for job_id in db.scalars(select(Job.id).where(Job.status == "queued").order_by(Job.id).limit(5)):
            claimed = db.execute(
                update(Job).where(Job.id == job_id, Job.status == "queued")
                .values(status="running", worker=worker, started_at=utcnow())
            ).rowcount
            db.commit()
            if claimed == 1:
                return db.get(Job, job_id)
    return None


def _finish(sessions: sessionmaker[Session], job_id: int, **values: Any) -> None:
    with sessions() as db:
        db.execute(update(Job).where(Job.id == job_id).values(finished_at=utcnow(), **values))
        db.commit()


def run_one(sessions: sessionmaker[Session], worker: str = "inline", kinds: Mapping[str, JobFunction] = JOB_KINDS) -> int | None:
    """Claim and run one queued job with the code of ``kinds``; returns its id, or None if none was queued."""
    job = _claim(sessions, worker)
    if job is None:
        return None
    ctx = JobContext(job.id, dict(job.params or {}), sessions, job.created_by)
    fn = kinds.get(job.kind)
    try:
        if fn is None:
            raise JobFailed(f"no worker code for job kind {job.kind!r}", field="kind")
        result = fn(ctx)
    except JobCancelled:
        _finish(sessions, job.id, status="cancelled", message="cancelled on request")
    except (JobFailed, ServiceError, NotFound, ValueError) as exc:
        field = getattr(exc, "field", None)
        _finish(sessions, job.id, status="failed", message=str(exc), error={"detail": str(exc), "field": field})
    except Exception as exc:  # a bug in a job must not kill the worker
        log.exception("job %s crashed", job.id)
        _finish(sessions, job.id, status="failed", message="internal error", error={"detail": f"{type(exc).__name__}: {exc}", "field": None})
    else:
        _finish(sessions, job.id, status="succeeded", progress=1.0, result=result)
    return job.id


class Worker:
    """Threads that run queued jobs until stopped."""

    def __init__(self, sessions: sessionmaker[Session], threads: int = 1, poll_seconds: float = 0.5,
                 kinds: Mapping[str, JobFunction] = JOB_KINDS) -> None:
        self.sessions, self.n_threads, self.poll, self.kinds = sessions, threads, poll_seconds, kinds
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.name = f"{socket.gethostname()}:{os.getpid()}"

    def _loop(self, index: int) -> None:
        name = f"{self.name}:{index}"
        while not self._stop.is_set():
            try:
                ran = run_one(self.sessions, name, self.kinds)
            except Exception:  # database hiccup: wait and retry
                log.exception("job worker error")
                ran = None
            if ran is None:
                wakeup.wait(self.poll)
                wakeup.clear()

    def start(self) -> None:
        for i in range(self.n_threads):
            t = threading.Thread(target=self._loop, args=(i,), name=f"refbike-job-{i}", daemon=True)
            t.start()
            self._threads.append(t)

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        wakeup.set()
        for t in self._threads:
            t.join(timeout)
        self._threads.clear()
