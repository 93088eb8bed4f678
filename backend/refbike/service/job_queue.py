"""The job queue as the routers and workers see it: submit, cancel, stop a recording, expire leases.

Jobs are rows of the ``jobs`` table; workers (``python -m refbike.service.jobs``, or threads of the
web process) claim them and hold a lease they renew while the job runs. A job whose lease expired
(its worker was killed, or lost the database) is released by :func:`expire_leases`: requeued when
running it again is safe and it was tried only once, else failed; its temporary files are removed,
a push it was doing is marked unconfirmed, and a device it was recording from is free again. The
kinds that exist are :data:`JOB_KIND_NAMES`; the code that runs each is the registry of
:mod:`refbike.service.jobs` (a test checks both name the same kinds).
"""

from __future__ import annotations

import glob
import hashlib
import shutil
import tempfile
import threading
from datetime import datetime
from typing import Any

from pydantic import BaseModel, ValidationError
from sqlalchemy import or_, select, update
from sqlalchemy.orm import Session, sessionmaker

from refbike.service.errors import Conflict, Invalid, NotFound
from refbike.service.job_params import JOB_PARAMS
from refbike.store.models import Job, Push, utcnow

__all__ = ["JOB_KIND_NAMES", "TERMINAL", "REQUEUE_SAFE", "MAX_ATTEMPTS", "wakeup", "validate_params", "submit_job",
           "get_job", "cancel_job", "stop_recording", "expire_leases", "lease_expired", "temp_prefix", "remove_temp_files"]

#: every kind of job a worker runs
JOB_KIND_NAMES: set[str] = set(JOB_PARAMS)
TERMINAL = frozenset({"succeeded", "failed", "cancelled"})
#: kinds that only compute and store their result in the job row: run again after a lost lease
REQUEUE_SAFE = frozenset({"sensitivity", "match_sensitivity", "analysis", "diagnosis"})
#: claims of one job at most (a job that kills its worker each time is failed, not retried forever)
MAX_ATTEMPTS = 2

#: set when a job is queued, so the worker threads of this process look at once
wakeup = threading.Event()


def _field(error: dict[str, Any], prefix: str) -> str:
    return ".".join([prefix, *(str(p) for p in error.get("loc", ()))]).strip(".")


def validate_params(kind: str, params: BaseModel | dict[str, Any], prefix: str = "params") -> dict[str, Any]:
    """The JSON of ``params`` checked against the kind's schema.

    Raises
    ------
    Invalid
        For an unknown kind (field ``kind``) or parameters the schema refuses (the field named).
    """
    schema = JOB_PARAMS.get(kind)
    if kind not in JOB_KIND_NAMES or schema is None:
        raise Invalid(f"unknown job kind {kind!r} (known: {', '.join(sorted(JOB_KIND_NAMES))})", "kind")
    try:
        model = params if isinstance(params, schema) else schema.model_validate(
            params.model_dump() if isinstance(params, BaseModel) else params)
    except ValidationError as exc:
        first = exc.errors()[0]
        field = _field(first, prefix)
        raise Invalid(f"{field}: {first.get('msg', 'invalid')}", field) from None
    return model.model_dump(mode="json", exclude_none=True)


def submit_job(db: Session, kind: str, params: BaseModel | dict[str, Any], user_id: int | None) -> Job:
    """Queue a job (committed by the caller); workers in this process are woken at once."""
    job = Job(kind=kind, params=validate_params(kind, params), status="queued", progress=0.0, created_by=user_id)
    db.add(job)
    db.flush()
    wakeup.set()
    return job


def get_job(db: Session, job_id: int) -> Job:
    row = db.get(Job, job_id)
    if row is None:
        raise NotFound(f"no job {job_id}", "job_id")
    return row


def temp_prefix(job_id: int, source: Session | sessionmaker[Session]) -> str:
    """The prefix of every temporary folder a job makes, so a lost job's files can be found.

    It names the database as well as the job: services on other databases (a second lab instance,
    parallel test workers) have their own job 1, whose files must not be taken for this one's.
    """
    bind = source.get_bind() if isinstance(source, Session) else source.kw["bind"]
    url = bind.engine.url.render_as_string(hide_password=True)
    return f"refbike-job-{hashlib.sha256(url.encode()).hexdigest()[:10]}-{job_id}-"


def remove_temp_files(job_id: int, db: Session) -> None:
    """Remove the temporary folders a job of ``db``'s database left (a worker killed mid-run cannot)."""
    for path in glob.glob(f"{tempfile.gettempdir()}/{temp_prefix(job_id, db)}*"):
        shutil.rmtree(path, ignore_errors=True)


def lease_expired(job: Job, now: datetime | None = None) -> bool:
    """True for a running job whose worker stopped renewing its lease."""
    return job.status == "running" and (job.lease_expires_at is None or job.lease_expires_at < (now or utcnow()))


def _release(db: Session, job: Job, now: datetime, status: str, message: str) -> bool:
    """Move a job with an expired lease to ``status`` and clean up after it; False if it changed meanwhile."""
    expired = or_(Job.lease_expires_at.is_(None), Job.lease_expires_at < now)
    values: dict[str, Any] = {"status": status, "message": message}
    if status == "queued":
        values.update(worker=None, lease_expires_at=None, heartbeat_at=None, started_at=None, progress=0.0)
    else:
        values.update(finished_at=now, error={"detail": message, "field": None})
    moved = db.execute(update(Job).where(Job.id == job.id, Job.status == "running", expired).values(**values)).rowcount
    if moved != 1:
        db.rollback()
        return False
    if job.kind == "push" and (push_id := (job.params or {}).get("push_id")) is not None:
        db.execute(update(Push).where(Push.id == push_id, Push.outcome == "pending")
                   .values(outcome="unconfirmed", finished_at=now,
                           detail="the worker stopped during the push; the device may or may not have activated the table"))
    db.commit()
    remove_temp_files(job.id, db)
    return True


def expire_leases(db: Session) -> list[int]:
    """Release every running job whose lease expired (see the module docstring); returns their ids."""
    now = utcnow()
    db.rollback()  # see the leases as committed now
    stale = list(db.scalars(select(Job).where(Job.status == "running",
                                              or_(Job.lease_expires_at.is_(None), Job.lease_expires_at < now))))
    released = []
    for job in stale:
        if job.kind in REQUEUE_SAFE and (job.attempts or 0) < MAX_ATTEMPTS:
            done = _release(db, job, now, "queued", f"requeued: its worker stopped (attempt {job.attempts} of {MAX_ATTEMPTS})")
        else:
            done = _release(db, job, now, "failed", "its worker stopped while running it (lease expired); nothing was stored")
        if done:
            released.append(job.id)
    if released:
        wakeup.set()
    return released


def cancel_job(db: Session, job: Job) -> Job:
    """Cancel a queued job at once, a running one at its next progress report, a lost one at once (committed)."""
    if job.status in TERMINAL:
        raise Conflict(f"job {job.id} has already {job.status}", "job_id")
    job_id = job.id
    if lease_expired(job):
        _release(db, job, utcnow(), "cancelled", "cancelled; its worker had stopped")
        return get_job(db, job_id)
    db.rollback()
    db.execute(update(Job).where(Job.id == job_id, Job.status == "queued")
               .values(status="cancelled", cancel_requested=True, finished_at=utcnow(), message="cancelled before it started"))
    db.execute(update(Job).where(Job.id == job_id, Job.status == "running").values(cancel_requested=True))
    db.commit()
    return get_job(db, job_id)


def stop_recording(db: Session, job: Job) -> Job:
    """End a recording and store its trial: a queued one is cancelled, a running one stops at its next tick,
    a lost one (its worker stopped) is failed at once, nothing stored."""
    if job.status in TERMINAL:
        raise Conflict(f"recording {job.id} has already {job.status}", "job_id")
    job_id = job.id
    if lease_expired(job):
        _release(db, job, utcnow(), "failed", "stopped; its worker had stopped, so nothing was stored")
        return get_job(db, job_id)
    db.rollback()
    db.execute(update(Job).where(Job.id == job_id, Job.status == "queued")
               .values(status="cancelled", cancel_requested=True, finished_at=utcnow(), message="stopped before it started"))
    db.execute(update(Job).where(Job.id == job_id, Job.status == "running").values(stop_requested=True))
    db.commit()
    return get_job(db, job_id)
