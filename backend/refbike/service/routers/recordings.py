"""Trial recordings from a device: start (a ``record`` background job) and stop.

A recording runs as a job (``refbike.service.jobs.record``); poll ``GET /api/jobs/{id}``: while it
records, ``result`` holds ``seconds_recorded`` and ``rows``; when it has succeeded, ``result.trial_id``
names the stored trial. ``POST /api/jobs/{id}/cancel`` discards a recording, ``POST
/api/recordings/{id}/stop`` ends it and stores the trial.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends
from sqlalchemy import select

from refbike.service.auth import PERMISSIONS, allowed
from refbike.service.deps import CurrentUser, SessionDep
from refbike.service.job_params import RecordingIn, RecordParams
from refbike.service.job_queue import expire_leases, submit_job
from refbike.service.job_queue import stop_recording as stop
from refbike.service.problems import Problem
from refbike.service.schemas import IdPath, JobOut
from refbike.service.serializers import job_out
from refbike.store.models import Device, Job, User
from refbike.store.repositories import NotFound

router = APIRouter(tags=["recordings"])

#: who may record: people who run trials (reviewers) and people who push tables (designers)
RECORD_PERMISSIONS = ("trials", "push")


async def _recorder(user: CurrentUser) -> User:
    if not any(allowed(user.role, p) for p in RECORD_PERMISSIONS):
        roles = ", ".join(sorted(set().union(*(PERMISSIONS[p] for p in RECORD_PERMISSIONS))))
        raise Problem(403, "Forbidden", f"role {user.role!r} may not record trials (needs one of: {roles})")
    return user


RecorderUser = Annotated[User, Depends(_recorder)]


def _running_recording(db, device_id: int) -> Job | None:
    for job in db.scalars(select(Job).where(Job.kind == "record", Job.status == "running")):
        if (job.params or {}).get("device_id") == device_id:
            return job
    return None


@router.post("/devices/{device_id}/recordings", response_model=JobOut, status_code=202,
             summary="Record a trial from the device (background job `record`; the trial is stored when it completes)",
             responses={409: {"description": "The device is retired or already recording"}})
def start_recording(device_id: IdPath, body: RecordingIn, user: RecorderUser, db: SessionDep) -> dict:
    device = db.get(Device, device_id)
    if device is None:
        raise NotFound(f"no device {device_id}", "device_id")
    if device.retired:
        raise Problem(409, "Conflict", f"device {device_id} is retired", "device_id")
    expire_leases(db)  # a recording whose worker died no longer holds the device
    busy = _running_recording(db, device_id)
    if busy is not None:
        raise Problem(409, "Conflict", f"device {device.name!r} is already recording (job {busy.id})", "device_id")
    job = submit_job(db, "record", RecordParams(device_id=device_id, **body.model_dump()), user.id)
    db.commit()
    return job_out(job)


@router.post("/recordings/{job_id}/stop", response_model=JobOut,
             summary="Stop a recording and store its trial (its creator or an admin)")
def stop_recording(job_id: IdPath, user: RecorderUser, db: SessionDep) -> dict:
    job = db.get(Job, job_id)
    if job is None or job.kind != "record":
        raise NotFound(f"no recording job {job_id}", "job_id")
    if job.created_by != user.id and not allowed(user.role, "admin"):
        raise Problem(403, "Forbidden", "only the recording's creator or an admin may stop it")
    return job_out(stop(db, job))
