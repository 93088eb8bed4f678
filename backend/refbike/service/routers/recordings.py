"""Trial recordings from a device: start (a ``record`` background job) and stop.

A recording runs as a job (``refbike.service.jobs.record``); poll ``GET /api/jobs/{id}``: while it
records, ``result`` holds ``seconds_recorded`` and ``rows``; when it has succeeded, ``result.trial_id``
names the stored trial. ``POST /api/jobs/{id}/cancel`` discards a recording, ``POST
/api/recordings/{id}/stop`` ends it and stores the trial.
"""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Depends
from pydantic import BaseModel, ConfigDict, Field, model_validator
from sqlalchemy import select

from refbike.service.auth import PERMISSIONS, allowed
from refbike.service.deps import CurrentUser, SessionDep
from refbike.service.job_queue import MAX_DURATION_S, stop_recording as stop, submit_job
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


class PerturbationIn(BaseModel):
    """What the simulated bike is pushed with while recording (real firmware refuses PERTURB)."""

    model_config = ConfigDict(extra="forbid")
    kind: Literal["impulse", "sine", "none"] = Field(description="impulse: lean-torque pushes; sine: hand-torque sine")
    amplitude: float | None = Field(default=None, gt=0, le=50, description="N m (default 40 for a 0.1 s impulse, 1 for a sine)")
    duration_s: float | None = Field(default=None, gt=0, le=MAX_DURATION_S, description="one impulse's length (default 0.1 s) or the sine's")
    every_s: float | None = Field(default=None, ge=1, le=600, description="impulse period, s (default 8)")
    first_s: float | None = Field(default=None, ge=0, le=600, description="first perturbation after this many seconds (default 3.5)")
    frequency_hz: float | None = Field(default=None, gt=0, le=100, description="sine frequency (default: the trial's)")


class RecordingIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    kind: Literal["impulse", "sine"]
    controller: Literal["sil", "mm"] = Field(description="sil: gain table off; mm: model matching on (the device is switched)")
    speed_mps: float = Field(gt=0, le=50)
    frequency_hz: float | None = Field(default=None, gt=0, le=100, description="sine trials: the input frequency")
    duration_s: float | None = Field(default=None, gt=0, le=MAX_DURATION_S, description="stop after this long; none: until stopped")
    perturbation: PerturbationIn | None = None
    legacy_csv: bool | None = Field(default=None, description="record the plain CSV stream; default: the device's notes say `legacy-csv`")

    @model_validator(mode="after")
    def _sine_needs_frequency(self) -> "RecordingIn":
        if self.kind == "sine" and self.frequency_hz is None:
            raise ValueError("frequency_hz: a sine trial needs its frequency")
        if self.kind == "impulse" and self.frequency_hz is not None:
            raise ValueError("frequency_hz: only sine trials have a frequency")
        return self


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
    busy = _running_recording(db, device_id)
    if busy is not None:
        raise Problem(409, "Conflict", f"device {device.name!r} is already recording (job {busy.id})", "device_id")
    params = {"device_id": device_id, **body.model_dump(exclude_none=True)}
    job = submit_job(db, "record", params, user.id)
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
