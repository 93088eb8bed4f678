"""The job queue as the routers see it: submit a job, cancel it, stop a recording.

Jobs are rows of the ``jobs`` table; workers (``python -m refbike.service.jobs``, or threads of the
web process) claim them. Which kinds exist is :data:`JOB_KIND_NAMES`; the code that runs each is
the registry of :mod:`refbike.service.jobs` (a test checks both name the same kinds).
"""

from __future__ import annotations

import threading
from typing import Any

from sqlalchemy import update
from sqlalchemy.orm import Session

from refbike.service.errors import Conflict, Invalid, NotFound
from refbike.store.models import Job, utcnow

__all__ = ["JOB_KIND_NAMES", "TERMINAL", "MAX_DURATION_S", "STOP_KEY", "wakeup", "submit_job", "get_job", "cancel_job",
           "stop_recording"]

#: every kind of job a worker runs
JOB_KIND_NAMES: set[str] = {"sensitivity", "match_sensitivity", "push", "analysis", "diagnosis", "record"}
TERMINAL = frozenset({"succeeded", "failed", "cancelled"})
#: longest recording when no duration is given (the ``record`` job then runs until stopped), s
MAX_DURATION_S = 1800.0
#: the key the stop route sets in a ``record`` job's params
STOP_KEY = "stop_requested"

#: set when a job is queued, so the worker threads of this process look at once
wakeup = threading.Event()


def submit_job(db: Session, kind: str, params: dict[str, Any], user_id: int | None) -> Job:
    """Queue a job (committed by the caller); workers in this process are woken at once."""
    if kind not in JOB_KIND_NAMES:
        raise Invalid(f"unknown job kind {kind!r} (known: {', '.join(sorted(JOB_KIND_NAMES))})", "kind")
    job = Job(kind=kind, params=params, status="queued", progress=0.0, created_by=user_id)
    db.add(job)
    db.flush()
    wakeup.set()
    return job


def get_job(db: Session, job_id: int) -> Job:
    row = db.get(Job, job_id)
    if row is None:
        raise NotFound(f"no job {job_id}", "job_id")
    return row


def cancel_job(db: Session, job: Job) -> Job:
    """Cancel a queued job at once, a running one at its next progress report (committed)."""
    if job.status in TERMINAL:
        raise Conflict(f"job {job.id} has already {job.status}", "job_id")
    job_id = job.id
    db.rollback()
    db.execute(update(Job).where(Job.id == job_id, Job.status == "queued")
               .values(status="cancelled", cancel_requested=True, finished_at=utcnow(), message="cancelled before it started"))
    db.execute(update(Job).where(Job.id == job_id, Job.status == "running").values(cancel_requested=True))
    db.commit()
    return get_job(db, job_id)


def stop_recording(db: Session, job: Job) -> Job:
    """End a recording and store its trial: a queued one is cancelled, a running one stops at its next tick."""
    if job.status in TERMINAL:
        raise Conflict(f"recording {job.id} has already {job.status}", "job_id")
    job_id, params = job.id, {**(job.params or {}), STOP_KEY: True}
    db.rollback()
    db.execute(update(Job).where(Job.id == job_id, Job.status == "queued")
               .values(status="cancelled", cancel_requested=True, finished_at=utcnow(), message="stopped before it started"))
    db.execute(update(Job).where(Job.id == job_id, Job.status == "running").values(params=params))
    db.commit()
    return get_job(db, job_id)
