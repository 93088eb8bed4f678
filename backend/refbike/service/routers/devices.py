"""Devices (bikes with their serial URL) and gain-table pushes (who, when, which table, outcome)."""

from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy import select

from refbike.service import device_push as svc
from refbike.service.deps import PusherUser, Reader, SessionDep, SettingsDep
from refbike.service.device_reachability import is_legacy_csv, probe_device
from refbike.service.problems import Problem
from refbike.service.schemas import DeviceIn, DeviceOut, DevicePatch, DeviceReachabilityOut, IdPath, PushIn, PushOut
from refbike.service.serializers import device_out, push_out, revision_out
from refbike.store.models import Device, Job, Push
from refbike.store.repositories import NotFound

router = APIRouter(tags=["devices"])


@router.get("/devices", response_model=list[DeviceOut], summary="List devices")
def list_devices(_: Reader, db: SessionDep) -> list[dict]:
    return [device_out(d) for d in db.scalars(select(Device).order_by(Device.id))]


@router.post("/devices", response_model=DeviceOut, status_code=201, summary="Register a device")
def create_device(body: DeviceIn, user: PusherUser, db: SessionDep, settings: SettingsDep) -> dict:
    return device_out(svc.create_device(db, settings, user.id, body.name, body.serial_url, body.notes))


@router.get("/devices/{device_id}", response_model=DeviceOut, summary="One device")
def get_device(device_id: IdPath, _: Reader, db: SessionDep) -> dict:
    return device_out(svc.load_device(db, device_id))


@router.get("/devices/{device_id}/reachability", response_model=DeviceReachabilityOut,
            summary="Whether the device answers now: HELLO, or a telemetry line from legacy CSV firmware "
                    "(opens its port for up to ~2 s)")
def device_reachability(device_id: IdPath, _: Reader, db: SessionDep) -> dict:
    row = svc.load_device(db, device_id)
    url, legacy = row.serial_url, is_legacy_csv(row)
    db.close()  # no database connection held while the port is probed
    return probe_device(url, legacy)


@router.patch("/devices/{device_id}", response_model=DeviceOut, summary="Edit a device (old values kept in the audit log)",
              responses={409: {"description": "Based on an outdated version; `current` holds the device now"}})
def patch_device(device_id: IdPath, body: DevicePatch, user: PusherUser, db: SessionDep, settings: SettingsDep) -> dict:
    try:
        row = svc.patch_device(db, settings, user.id, device_id, body.version,
                               body.model_dump(exclude_unset=True, exclude={"version"}))
    except svc.DeviceVersionConflict as exc:
        raise Problem(409, exc.title, str(exc), exc.field, current=revision_out(exc.current)) from None
    return device_out(row)


@router.post("/devices/{device_id}/pushes", response_model=PushOut, status_code=202,
             summary="Push a gain table to the device (runs as a background job; poll the push). A compensated table "
                     "is judged under the nominal plant, the diagnosed model of its run and that model at its 95 % edges")
def create_push(device_id: IdPath, body: PushIn, user: PusherUser, db: SessionDep) -> dict:
    done = svc.prepare_push(db, device_id, body.gain_table_id, body.confirm_device, body.confirm_table_hash, user.id)
    return push_out(done.push, done.job.id, table_hash=done.table_hash, safety=done.safety)


def _push_out(db, p: Push, job: Job | None = None) -> dict:
    params = (job.params or {}) if job is not None else {}
    return push_out(p, job.id if job is not None else None, table_hash=svc.push_table_hash(db, p), safety=params.get("safety"))


@router.get("/devices/{device_id}/pushes", response_model=list[PushOut], summary="Pushes to one device, newest first")
def list_device_pushes(device_id: IdPath, _: Reader, db: SessionDep) -> list[dict]:
    svc.load_device(db, device_id)
    jobs = svc.push_jobs(db)
    return [_push_out(db, p, jobs.get(p.id)) for p in db.scalars(select(Push).where(Push.device_id == device_id).order_by(Push.id.desc()))]


@router.get("/pushes", response_model=list[PushOut], summary="Every push, newest first")
def list_pushes(_: Reader, db: SessionDep) -> list[dict]:
    jobs = svc.push_jobs(db)
    return [_push_out(db, p, jobs.get(p.id)) for p in db.scalars(select(Push).order_by(Push.id.desc()))]


@router.get("/pushes/{push_id}", response_model=PushOut, summary="One push")
def get_push(push_id: IdPath, _: Reader, db: SessionDep) -> dict:
    push = db.get(Push, push_id)
    if push is None:
        raise NotFound(f"no push {push_id}", "push_id")
    return _push_out(db, push, svc.push_job(db, push_id))
