"""Devices and gain-table pushes, without HTTP: registering and editing devices, and preparing a
push (confirmations, the safety gate, the refused push logged, the push job submitted).

The gate judges a plain table against its design (reference + SIL on the nominal plant); a
compensated table also under the diagnosed model of the run it came from and that model at the
edges of its 95 % intervals (:func:`refbike.diagnosis.safety_models.check_compensated`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from refbike.dynamics.errors import MatchingInfeasible
from refbike.service.design_loading import solve_revision
from refbike.service.device_urls import check_device_url
from refbike.service.diagnosis_model import compensated_gate
from refbike.service.encoding import plain
from refbike.service.errors import Conflict, Invalid
from refbike.service.gain_table_store import push_gate
from refbike.service.job_queue import submit_job
from refbike.service.settings import Settings
from refbike.store.models import AuditEvent, Device, Job, Push, StoredGainTable
from refbike.store.repositories import NotFound

__all__ = ["load_device", "create_device", "patch_device", "DeviceVersionConflict", "PreparedPush", "prepare_push",
           "safety_gate", "push_job", "push_jobs", "push_table_hash"]


def load_device(db: Session, device_id: int) -> Device:
    row = db.get(Device, device_id)
    if row is None:
        raise NotFound(f"no device {device_id}", "device_id")
    return row


def create_device(db: Session, settings: Settings, user_id: int, name: str, serial_url: str, notes: str) -> Device:
    """Register a device (committed); its URL must pass the settings' policy and its name be free."""
    check_device_url(settings, serial_url)
    if db.scalar(select(Device.id).where(Device.name == name)) is not None:
        raise Conflict(f"device name {name!r} is taken", "name")
    row = Device(name=name, serial_url=serial_url, notes=notes, version=1, created_by=user_id)
    db.add(row)
    db.commit()
    return row


class DeviceVersionConflict(Conflict):
    """The edit started from an outdated version; ``current`` is the device now."""

    default_title = "Version conflict"

    def __init__(self, message: str, current: Device) -> None:
        super().__init__(message, "version")
        self.current = current


def patch_device(db: Session, settings: Settings, user_id: int, device_id: int, version: int, changes: dict[str, Any]) -> Device:
    """Apply ``changes`` to a device if it is still at ``version`` (optimistic lock); the old values go to the audit log."""
    if changes.get("serial_url") is not None:
        check_device_url(settings, changes["serial_url"])
    row = load_device(db, device_id)
    if "name" in changes and db.scalar(select(Device.id).where(Device.name == changes["name"], Device.id != device_id)):
        raise Conflict(f"device name {changes['name']!r} is taken", "name")
    old = {k: getattr(row, k) for k in changes}
    db.rollback()
    moved = db.execute(update(Device).where(Device.id == device_id, Device.version == version)
                       .values(version=version + 1, **changes)).rowcount
    if moved != 1:
        db.rollback()
        current = load_device(db, device_id)
        raise DeviceVersionConflict(f"based on version {version}, but the device is at version {current.version}", current)
    db.add(AuditEvent(user_id=user_id, action="device_changed", entity="device", entity_id=device_id,
                      detail={"old": old, "new": changes, "version": version + 1}))
    db.commit()
    return load_device(db, device_id)


@dataclass(frozen=True)
class PreparedPush:
    push: Push
    job: Job
    table_hash: str
    safety: dict[str, Any]


def prepare_push(db: Session, device_id: int, gain_table_id: int, confirm_device: str | None, confirm_table_hash: str | None,
                 user_id: int) -> PreparedPush:
    """Check the confirmations and the safety gate, then record the push and submit its job (committed).

    Raises
    ------
    Invalid
        A missing table or confirmation; ``Refused by the safety gate`` (with the refused push's
        id and the checks) when the gate fails, after logging the refused push.
    Conflict
        A retired device.
    """
    device = load_device(db, device_id)
    if device.retired:
        raise Conflict(f"device {device_id} is retired", "device_id")
    table = db.get(StoredGainTable, gain_table_id)
    if table is None:
        raise Invalid(f"no gain table {gain_table_id}", "gain_table_id")
    if confirm_device != device.name:
        raise Invalid(f"type the device's name {device.name!r} to confirm the push", "confirm_device", "Confirmation needed")
    if not confirm_table_hash or not table.content_hash.startswith(confirm_table_hash):
        raise Invalid(f"give the table's hash {table.content_hash[:12]}... to confirm the push", "confirm_table_hash",
                      "Confirmation needed")
    safety = safety_gate(db, device_id, table, user_id)
    push = Push(device_id=device_id, gain_table_id=gain_table_id, user_id=user_id, outcome="pending")
    db.add(push)
    db.flush()
    # the gate's report travels with the push's job, so every push shows what was checked
    job = submit_job(db, "push", {"push_id": push.id, "safety": safety, "table_hash": table.content_hash}, user_id)
    db.commit()
    return PreparedPush(push, job, table.content_hash, safety)


def _gate_report(db: Session, table: StoredGainTable) -> tuple[Any, list[str]]:
    """The gate's report (or None) and its failures for a stored table."""
    if table.design_revision is None:
        return None, ["the safety gate needs the design the table was computed from; store it with its design"]
    try:
        if table.compensation:
            report = compensated_gate(db, table)
        else:
            report = push_gate(solve_revision(table.design_revision), table.speeds, table.F_total, table.G)
    except (Invalid, MatchingInfeasible, ValueError) as exc:
        return None, [f"the design cannot be checked: {exc}"]
    return report, report.failures()


def safety_gate(db: Session, device_id: int, table: StoredGainTable, user_id: int) -> dict[str, Any]:
    """The gate's report (each check with its value and limit) when the table passes; else the
    refused push is logged (``not_sent``) and :class:`Invalid` raised with the checks."""
    report, failures = _gate_report(db, table)
    if not failures:
        return plain(report.to_dict())
    refused = Push(device_id=device_id, gain_table_id=table.id, user_id=user_id, outcome="not_sent",
                   detail="refused by the safety gate: " + "; ".join(failures))
    db.add(refused)
    db.commit()
    raise Invalid("; ".join(failures), "gain_table_id", "Refused by the safety gate", push_id=refused.id,
                  checks=plain(report.to_dict())["checks"] if report is not None else [])


def push_job(db: Session, push_id: int) -> Job | None:
    """The job of one push (the newest, if it was ever resubmitted)."""
    for job in db.scalars(select(Job).where(Job.kind == "push").order_by(Job.id.desc())):
        if (job.params or {}).get("push_id") == push_id:
            return job
    return None


def push_jobs(db: Session) -> dict[int, Job]:
    """Each push's job (newest first wins), looked up once for a list."""
    jobs: dict[int, Job] = {}
    for job in db.scalars(select(Job).where(Job.kind == "push").order_by(Job.id.desc())):
        jobs.setdefault((job.params or {}).get("push_id"), job)
    return jobs


def push_table_hash(db: Session, push: Push) -> str | None:
    table = db.get(StoredGainTable, push.gain_table_id)
    return table.content_hash if table is not None else None
