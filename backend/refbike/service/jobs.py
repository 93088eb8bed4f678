"""Background jobs: a table of jobs, worker threads that claim them, progress and cancel.

The web process runs the worker threads itself by default (``REFBIKE_JOBS_IN_PROCESS``); a separate
worker runs ``python -m refbike.service.jobs`` against the same database. Claiming is a conditional
UPDATE (``status='queued'`` -> ``'running'``), so several workers never run one job twice. A job
reports progress through :meth:`JobContext.progress`, which is also where a cancel request is seen.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

from sqlalchemy import select, update
from sqlalchemy.orm import Session, sessionmaker

from refbike.store.models import Job, utcnow

__all__ = ["JOB_KINDS", "job_kind", "JobContext", "JobCancelled", "JobFailed", "submit_job", "run_one", "Worker", "main"]

log = logging.getLogger("refbike.jobs")

TERMINAL = frozenset({"succeeded", "failed", "cancelled"})


class JobCancelled(Exception):
    """Raised inside a job when its cancel was requested."""


class JobFailed(Exception):
    """A job's expected failure: ``field`` names the parameter at fault (if any)."""

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


@dataclass
class JobContext:
    job_id: int
    params: dict[str, Any]
    sessions: sessionmaker[Session]
    user_id: int | None = None

    def cancelled(self) -> bool:
        """True once a cancel was requested (for computations that stop on their own)."""
        with self.sessions() as db:
            job = db.get(Job, self.job_id)
            return job is None or bool(job.cancel_requested)

    def progress(self, fraction: float, message: str = "") -> None:
        """Record progress (0..1); raises :class:`JobCancelled` if a cancel was requested."""
        with self.sessions() as db:
            job = db.get(Job, self.job_id)
            if job is None or job.cancel_requested:
                raise JobCancelled()
            job.progress = float(min(max(fraction, 0.0), 1.0))
            if message:
                job.message = message
            db.commit()


JobFunction = Callable[[JobContext], Any]
JOB_KINDS: dict[str, JobFunction] = {}


def job_kind(name: str) -> Callable[[JobFunction], JobFunction]:
    def register(fn: JobFunction) -> JobFunction:
        JOB_KINDS[name] = fn
        return fn

    return register


_wakeup = threading.Event()


def submit_job(db: Session, kind: str, params: dict[str, Any], user_id: int | None) -> Job:
    """Queue a job (committed by the caller); workers in this process are woken at once."""
    if kind not in JOB_KINDS:
        raise JobFailed(f"unknown job kind {kind!r} (known: {', '.join(sorted(JOB_KINDS))})", field="kind")
    job = Job(kind=kind, params=params, status="queued", progress=0.0, created_by=user_id)
    db.add(job)
    db.flush()
    _wakeup.set()
    return job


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


def run_one(sessions: sessionmaker[Session], worker: str = "inline") -> int | None:
    """Claim and run one queued job; returns its id, or None if none was queued."""
    job = _claim(sessions, worker)
    if job is None:
        return None
    ctx = JobContext(job.id, dict(job.params or {}), sessions, job.created_by)
    fn = JOB_KINDS.get(job.kind)
    try:
        if fn is None:
            raise JobFailed(f"no worker code for job kind {job.kind!r}", field="kind")
        result = fn(ctx)
    except JobCancelled:
        _finish(sessions, job.id, status="cancelled", message="cancelled on request")
    except (JobFailed, ValueError) as exc:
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

    def __init__(self, sessions: sessionmaker[Session], threads: int = 1, poll_seconds: float = 0.5) -> None:
        self.sessions, self.n_threads, self.poll = sessions, threads, poll_seconds
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self.name = f"{socket.gethostname()}:{os.getpid()}"

    def _loop(self, index: int) -> None:
        name = f"{self.name}:{index}"
        while not self._stop.is_set():
            try:
                ran = run_one(self.sessions, name)
            except Exception:  # database hiccup: wait and retry
                log.exception("job worker error")
                ran = None
            if ran is None:
                _wakeup.wait(self.poll)
                _wakeup.clear()

    def start(self) -> None:
        for i in range(self.n_threads):
            t = threading.Thread(target=self._loop, args=(i,), name=f"refbike-job-{i}", daemon=True)
            t.start()
            self._threads.append(t)

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        _wakeup.set()
        for t in self._threads:
            t.join(timeout)
        self._threads.clear()


def main() -> None:  # pragma: no cover - exercised by docker-compose
    """Run a standalone worker: ``python -m refbike.service.jobs``."""
    from refbike.service import job_kinds  # noqa: F401  (registers the kinds)
    from refbike.service.db import make_engine, make_sessionmaker
    from refbike.service.settings import Settings

    settings = Settings()
    logging.basicConfig(level=settings.log_level.upper())
    engine = make_engine(settings.sqlalchemy_url)
    worker = Worker(make_sessionmaker(engine), settings.jobs_threads, settings.jobs_poll_seconds)
    worker.start()
    log.info("job worker %s running against %s", worker.name, engine.url.render_as_string(hide_password=True))
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        worker.stop()


if __name__ == "__main__":  # pragma: no cover
    main()
