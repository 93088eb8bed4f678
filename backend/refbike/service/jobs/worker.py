"""Worker threads that claim queued jobs, hold their lease and run them with the code of the registry.

The web process runs worker threads itself by default (``REFBIKE_JOBS_IN_PROCESS``); a separate
worker runs ``python -m refbike.service.jobs`` against the same database. Claiming is a conditional
UPDATE (``status='queued'`` -> ``'running'``), so several workers never run one job twice. While a
job runs, a heartbeat renews its lease every third of ``jobs_lease_seconds``; at start-up and
every half lease a worker releases the jobs whose lease expired
(:func:`refbike.service.job_queue.expire_leases`). A job reports progress through
:meth:`JobContext.progress`, which is also where a cancel request is seen.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from datetime import timedelta
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session, sessionmaker

from refbike.service.errors import ServiceError
from refbike.service.job_queue import expire_leases, validate_params, wakeup
from refbike.service.jobs.context import JobCancelled, JobContext, JobFailed, JobFunction
from refbike.service.jobs.registry import JOB_KINDS
from refbike.service.settings import Settings
from refbike.store.models import Job, utcnow
from refbike.store.repositories import NotFound

__all__ = ["run_one", "Worker", "DEFAULT_LEASE_SECONDS"]

log = logging.getLogger("refbike.jobs")

#: the lease when no settings are given (``Settings.jobs_lease_seconds``)
DEFAULT_LEASE_SECONDS = Settings.model_fields["jobs_lease_seconds"].default


def _claim(sessions: sessionmaker[Session], worker: str, lease: float) -> Job | None:
    with sessions() as db:
        for job_id in db.scalars(select(Job.id).where(Job.status == "queued").order_by(Job.id).limit(5)):
            now = utcnow()
            claimed = db.execute(
                update(Job).where(Job.id == job_id, Job.status == "queued")
                .values(status="running", worker=worker, started_at=now, heartbeat_at=now,
                        lease_expires_at=now + timedelta(seconds=lease), attempts=Job.attempts + 1)
            ).rowcount
            db.commit()
            if claimed == 1:
                return db.get(Job, job_id)
    return None


def _finish(sessions: sessionmaker[Session], job_id: int, worker: str, **values: Any) -> None:
    """Store the outcome, unless the job is no longer this worker's (its lease was lost and it was released)."""
    with sessions() as db:
        db.execute(update(Job).where(Job.id == job_id, Job.status == "running", Job.worker == worker)
                   .values(finished_at=utcnow(), lease_expires_at=None, **values))
        db.commit()


@contextmanager
def _heartbeat(sessions: sessionmaker[Session], job_id: int, worker: str, lease: float) -> Iterator[None]:
    """Renew the job's lease every third of ``lease`` seconds while the block runs."""
    stop = threading.Event()

    def beat() -> None:
        while not stop.wait(lease / 3):
            try:
                with sessions() as db:
                    now = utcnow()
                    db.execute(update(Job).where(Job.id == job_id, Job.status == "running", Job.worker == worker)
                               .values(heartbeat_at=now, lease_expires_at=now + timedelta(seconds=lease)))
                    db.commit()
            except Exception:  # a missed beat is retried; the lease covers two more
                log.warning("heartbeat of job %s failed", job_id, exc_info=True)

    thread = threading.Thread(target=beat, name=f"refbike-job-{job_id}-heartbeat", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()


def run_one(sessions: sessionmaker[Session], worker: str = "inline", kinds: Mapping[str, JobFunction] = JOB_KINDS,
            settings: Settings | None = None) -> int | None:
    """Claim and run one queued job with the code of ``kinds``; returns its id, or None if none was queued."""
    lease = settings.jobs_lease_seconds if settings is not None else DEFAULT_LEASE_SECONDS
    job = _claim(sessions, worker, lease)
    if job is None:
        return None
    finish = lambda **values: _finish(sessions, job.id, worker, **values)  # noqa: E731
    with _heartbeat(sessions, job.id, worker, lease):
        try:
            fn = kinds.get(job.kind)
            if fn is None:
                raise JobFailed(f"no worker code for job kind {job.kind!r}", field="kind")
            params = validate_params(job.kind, job.params or {})
            result = fn(JobContext(job.id, params, sessions, job.created_by, worker, settings))
        except JobCancelled:
            finish(status="cancelled", message="cancelled on request")
        except (JobFailed, ServiceError, NotFound, ValueError) as exc:
            field = getattr(exc, "field", None)
            finish(status="failed", message=str(exc), error={"detail": str(exc), "field": field})
        except Exception as exc:  # a bug in a job must not kill the worker
            log.exception("job %s crashed", job.id)
            finish(status="failed", message="internal error", error={"detail": f"{type(exc).__name__}: {exc}", "field": None})
        else:
            finish(status="succeeded", progress=1.0, result=result)
    return job.id


class Worker:
    """Threads that run queued jobs until stopped, and release the jobs of workers that died."""

    def __init__(self, sessions: sessionmaker[Session], threads: int = 1, poll_seconds: float = 0.5,
                 kinds: Mapping[str, JobFunction] = JOB_KINDS, settings: Settings | None = None) -> None:
        self.sessions, self.n_threads, self.poll, self.kinds, self.settings = sessions, threads, poll_seconds, kinds, settings
        self.lease = settings.jobs_lease_seconds if settings is not None else DEFAULT_LEASE_SECONDS
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.name = f"{socket.gethostname()}:{os.getpid()}"

    def expire(self) -> list[int]:
        """Release the jobs whose lease expired (logged)."""
        with self.sessions() as db:
            released = expire_leases(db)
        if released:
            log.warning("released jobs %s: their worker stopped", released)
        return released

    def _reaper(self) -> None:
        while not self._stop.wait(self.lease / 2):
            try:
                self.expire()
            except Exception:  # database hiccup: try again next round
                log.exception("releasing expired jobs failed")

    def _loop(self, index: int) -> None:
        name = f"{self.name}:{index}"
        while not self._stop.is_set():
            try:
                ran = run_one(self.sessions, name, self.kinds, self.settings)
            except Exception:  # database hiccup: wait and retry
                log.exception("job worker error")
                ran = None
            if ran is None:
                wakeup.wait(self.poll)
                wakeup.clear()

    def start(self) -> None:
        try:
            self.expire()
        except Exception:
            log.exception("releasing expired jobs failed")
        targets = [(self._loop, (i,), f"refbike-job-{i}") for i in range(self.n_threads)]
        targets.append((self._reaper, (), "refbike-job-reaper"))
        for target, args, name in targets:
            t = threading.Thread(target=target, args=args, name=name, daemon=True)
            t.start()
            self._threads.append(t)

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        wakeup.set()
        for t in self._threads:
            t.join(timeout)
        self._threads.clear()
