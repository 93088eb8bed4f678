"""Devices (bikes with their serial URL) and gain-table pushes (who, when, which table, outcome)."""

from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy import select, update

from refbike.dynamics.errors import MatchingInfeasible
from refbike.service.deps import PusherUser, Reader, SessionDep, SettingsDep
from refbike.service.design_loading import solve_revision
from refbike.service.device_reachability import is_legacy_csv, probe_device
from refbike.service.device_urls import check_device_url
from refbike.service.encoding import plain
from refbike.service.errors import Invalid
from refbike.service.gain_table_store import push_gate
from refbike.service.job_queue import submit_job
from refbike.service.problems import Problem
from refbike.service.schemas import DeviceIn, DeviceOut, DevicePatch, DeviceReachabilityOut, IdPath, PushIn, PushOut
from refbike.service.serializers import device_out, push_out, revision_out
from refbike.store.models import AuditEvent, Device, Job, Push, StoredGainTable
from refbike.store.repositories import NotFound

router = APIRouter(tags=["devices"])


def _device(db, device_id: int) -> Device:
    row = db.get(Device, device_id)
    if row is None:
        raise NotFound(f"no device {device_id}", "device_id")
    return row


@router.get("/devices", response_model=list[DeviceOut], summary="List devices")
def list_devices(_: Reader, db: SessionDep) -> list[dict]:
    return [device_out(d) for d in db.scalars(select(Device).order_by(Device.id))]


@router.post("/devices", response_model=DeviceOut, status_code=201, summary="Register a device")
def create_device(body: DeviceIn, user: PusherUser, db: SessionDep, settings: SettingsDep) -> dict:
    check_device_url(settings, body.serial_url)
    if db.scalar(select(Device.id).where(Device.name == body.name)) is not None:
        raise Problem(409, "Conflict", f"device name {body.name!r} is taken", "name")
    row = Device(name=body.name, serial_url=body.serial_url, notes=body.notes, version=1, created_by=user.id)
    db.add(row)
    db.commit()
    return device_out(row)


@router.get("/devices/{device_id}", response_model=DeviceOut, summary="One device")
def get_device(device_id: IdPath, _: Reader, db: SessionDep) -> dict:
    return device_out(_device(db, device_id))


@router.get("/devices/{device_id}/reachability", response_model=DeviceReachabilityOut,
            summary="Whether the device answers now: HELLO, or a telemetry line from legacy CSV firmware "
                    "(opens its port for up to ~2 s)")
def device_reachability(device_id: IdPath, _: Reader, db: SessionDep) -> dict:
    row = _device(db, device_id)
    url, legacy = row.serial_url, is_legacy_csv(row)
    db.close()  # no database connection held while the port is probed
    return probe_device(url, legacy)


@router.patch("/devices/{device_id}", response_model=DeviceOut, summary="Edit a device (old values kept in the audit log)",
              responses={409: {"description": "Based on an outdated version; `current` holds the device now"}})
def patch_device(device_id: IdPath, body: DevicePatch, user: PusherUser, db: SessionDep, settings: SettingsDep) -> dict:
    if body.serial_url is not None:
        check_device_url(settings, body.serial_url)
    row = _device(db, device_id)
    changes = body.model_dump(exclude_unset=True, exclude={"version"})
    if "name" in changes and db.scalar(select(Device.id).where(Device.name == changes["name"], Device.id != device_id)):
        raise Problem(409, "Conflict", f"device name {changes['name']!r} is taken", "name")
    old = {k: getattr(row, k) for k in changes}
    db.rollback()
    moved = db.execute(update(Device).where(Device.id == device_id, Device.version == body.version)
                       .values(version=body.version + 1, **changes)).rowcount
    if moved != 1:
        db.rollback()
        current = _device(db, device_id)
        raise Problem(409, "Version conflict", f"based on version {body.version}, but the device is at version {current.version}",
                      "version", current=revision_out(current))
    db.add(AuditEvent(user_id=user.id, action="device_changed", entity="device", entity_id=device_id,
                      detail={"old": old, "new": changes, "version": body.version + 1}))
    db.commit()
    return device_out(_device(db, device_id))


@router.post("/devices/{device_id}/pushes", response_model=PushOut, status_code=202,
             summary="Push a gain table to the device (runs as a background job; poll the push)")
def create_push(device_id: IdPath, body: PushIn, user: PusherUser, db: SessionDep) -> dict:
    device = _device(db, device_id)
    if device.retired:
        raise Problem(409, "Conflict", f"device {device_id} is retired", "device_id")
    table = db.get(StoredGainTable, body.gain_table_id)
    if table is None:
        raise Problem(422, "Invalid request", f"no gain table {body.gain_table_id}", "gain_table_id")
    if body.confirm_device != device.name:
        raise Problem(422, "Confirmation needed", f"type the device's name {device.name!r} to confirm the push", "confirm_device")
    if not body.confirm_table_hash or not table.content_hash.startswith(body.confirm_table_hash):
        raise Problem(422, "Confirmation needed", f"give the table's hash {table.content_hash[:12]}... to confirm the push",
                      "confirm_table_hash")
    safety = _safety_gate(db, device_id, table, user.id)
    push = Push(device_id=device_id, gain_table_id=body.gain_table_id, user_id=user.id, outcome="pending")
    db.add(push)
    db.flush()
    # the gate's report travels with the push's job, so every push shows what was checked
    job = submit_job(db, "push", {"push_id": push.id, "safety": safety, "table_hash": table.content_hash}, user.id)
    db.commit()
    return push_out(push, job.id, table_hash=table.content_hash, safety=safety)


def _safety_gate(db, device_id: int, table: StoredGainTable, user_id: int) -> dict:
    """Refuse (and log) a push whose table fails the safety gate or cannot be checked; the gate's
    report (each check with its value and limit) when it passes."""
    if table.design_revision is None:
        failures = ["the safety gate needs the design the table was computed from; store it with its design"]
        report = None
    else:
        try:
            report = push_gate(solve_revision(table.design_revision), table.speeds, table.F_total, table.G)
            failures = report.failures()
        except (Invalid, MatchingInfeasible, ValueError) as exc:
            report, failures = None, [f"the design cannot be checked: {exc}"]
    if not failures:
        return plain(report.to_dict())
    refused = Push(device_id=device_id, gain_table_id=table.id, user_id=user_id, outcome="not_sent",
                   detail="refused by the safety gate: " + "; ".join(failures))
    db.add(refused)
    db.commit()
    raise Problem(422, "Refused by the safety gate", "; ".join(failures), "gain_table_id", push_id=refused.id,
                  checks=plain(report.to_dict())["checks"] if report is not None else [])


def _push_job(db, push_id: int) -> Job | None:
    for job in db.scalars(select(Job).where(Job.kind == "push").order_by(Job.id.desc())):
        if (job.params or {}).get("push_id") == push_id:
            return job
    return None


def _push_jobs(db) -> dict[int, Job]:
    """Each push's job (newest first wins), looked up once for a list."""
    jobs: dict[int, Job] = {}
    for job in db.scalars(select(Job).where(Job.kind == "push").order_by(Job.id.desc())):
        jobs.setdefault((job.params or {}).get("push_id"), job)
    return jobs


def _push_out(db, p: Push, job: Job | None = None) -> dict:
    table = db.get(StoredGainTable, p.gain_table_id)
    params = (job.params or {}) if job is not None else {}
    return push_out(p, job.id if job is not None else None, table_hash=table.content_hash if table else None,
                    safety=params.get("safety"))


@router.get("/devices/{device_id}/pushes", response_model=list[PushOut], summary="Pushes to one device, newest first")
def list_device_pushes(device_id: IdPath, _: Reader, db: SessionDep) -> list[dict]:
    _device(db, device_id)
    jobs = _push_jobs(db)
    return [_push_out(db, p, jobs.get(p.id)) for p in db.scalars(select(Push).where(Push.device_id == device_id).order_by(Push.id.desc()))]


@router.get("/pushes", response_model=list[PushOut], summary="Every push, newest first")
def list_pushes(_: Reader, db: SessionDep) -> list[dict]:
    jobs = _push_jobs(db)
    return [_push_out(db, p, jobs.get(p.id)) for p in db.scalars(select(Push).order_by(Push.id.desc()))]


@router.get("/pushes/{push_id}", response_model=PushOut, summary="One push")
def get_push(push_id: IdPath, _: Reader, db: SessionDep) -> dict:
    push = db.get(Push, push_id)
    if push is None:
        raise NotFound(f"no push {push_id}", "push_id")
    return _push_out(db, push, _push_job(db, push_id))
