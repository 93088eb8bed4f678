"""The trial store: recordings kept verbatim with their sha256, their metadata parsed once.

An upload and a recording from a device both go through :func:`store_trial`: the bytes are
refused when already stored (:class:`Conflict` naming the stored trial), parsed by the trials
reader (a refusal names the line and column at fault) and only then inserted.
"""

from __future__ import annotations

import hashlib
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from refbike.service.errors import Conflict, Invalid, NotFound
from refbike.store.models import AuditEvent, StoredTrial, utcnow
from refbike.trials.errors import RecordingError
from refbike.trials.reader import read_recording, scan_recording
from refbike.trials.recording import Recording, TrialMetadata

__all__ = ["get_trial", "parse_trial", "store_trial", "read_trial", "existing_trial_id", "edit_trial", "archive_trial",
           "trial_history", "EDITABLE"]

#: what a person may correct after an upload (the bytes never change)
EDITABLE = ("kind", "controller", "speed_mps", "frequency_hz", "notes")


def get_trial(db: Session, trial_id: int) -> StoredTrial:
    """The stored trial ``trial_id``; :class:`NotFound` (404) when there is none."""
    row = db.get(StoredTrial, trial_id)
    if row is None:
        raise NotFound(f"no trial {trial_id}", "trial_id")
    return row


def parse_trial(content: bytes, filename: str, kind: str | None, controller: str | None, speed_mps: float | None,
                frequency_hz: float | None) -> dict[str, Any]:
    """Parsed metadata of a recording (``meta`` of the trial row).

    The file is checked as fully as when it is read, in bounded memory (no samples are kept).
    Seconds of work for a large file: call it from a worker thread, not the event loop.

    Raises
    ------
    Invalid
        Naming the metadata field, or the line and column of the file, at fault.
    """
    try:
        form = TrialMetadata(kind=kind, controller=controller, speed_mps=speed_mps, frequency_hz=frequency_hz,
                             source="form" if any(v is not None for v in (kind, controller, speed_mps, frequency_hz)) else "")
    except ValueError as exc:
        raise Invalid(str(exc), str(exc).split(":", 1)[0], "Invalid trial metadata") from None
    try:
        rec = scan_recording(content, metadata=form, name=filename)
    except RecordingError as exc:
        where = "file" if exc.line is None else f"file:line {exc.line}" + (f", column {exc.column}" if exc.column else "")
        raise Invalid(str(exc), where, "Recording refused") from None
    return {"metadata": rec.metadata.as_dict(), "columns": list(rec.names), "rows": int(rec.n_rows),
            "sample_rate_hz": float(rec.sample_rate_hz), "duration_s": float(rec.n_rows / rec.sample_rate_hz)}


def existing_trial_id(db: Session, digest: str) -> int | None:
    """The id of the trial holding the bytes with sha256 ``digest``, if stored."""
    return db.scalar(select(StoredTrial.id).where(StoredTrial.sha256 == digest))


def store_trial(db: Session, content: bytes, filename: str, user_id: int | None, *, kind: str | None = None,
                controller: str | None = None, speed_mps: float | None = None, frequency_hz: float | None = None,
                extra_meta: dict[str, Any] | None = None) -> StoredTrial:
    """Parse and insert a recording (committed).

    Raises
    ------
    Conflict
        When these exact bytes are already stored (field ``file``).
    Invalid
        When the recording or its metadata is refused (:func:`parse_trial`).
    """
    digest = hashlib.sha256(content).hexdigest()
    existing = existing_trial_id(db, digest)
    if existing is not None:
        raise Conflict(f"these bytes are already stored as trial {existing}", "file")
    meta = parse_trial(content, filename, kind, controller, speed_mps, frequency_hz)
    meta.update(extra_meta or {})
    m = meta["metadata"]
    row = StoredTrial(filename=filename, content=content, sha256=digest, size=len(content), kind=m["kind"],
                controller=m["controller"], speed_mps=m["speed_mps"], frequency_hz=m["frequency_hz"], meta=meta,
                review_status="pending", created_by=user_id)
    db.add(row)
    db.commit()
    return row


def read_trial(trial: StoredTrial) -> Recording:
    """The stored bytes of ``trial`` read as a recording with its stored metadata."""
    meta = TrialMetadata(kind=trial.kind, controller=trial.controller, speed_mps=trial.speed_mps,
                         frequency_hz=trial.frequency_hz, source="form")
    return read_recording(trial.content, metadata=meta, name=trial.filename)


def edit_trial(db: Session, trial_id: int, changes: dict[str, Any], user_id: int | None) -> StoredTrial:
    """Correct a trial's metadata (committed); the replaced values go to the audit log.

    Parameters
    ----------
    changes : dict
        Some of :data:`EDITABLE`; ``None`` clears a value (``notes`` excepted).

    Raises
    ------
    Invalid
        When the result is not a valid description of a trial (e.g. a sine trial without its
        frequency), naming the field.
    """
    row = get_trial(db, trial_id)
    unknown = set(changes) - set(EDITABLE)
    if unknown:
        raise Invalid(f"{sorted(unknown)[0]} cannot be edited (only {', '.join(EDITABLE)})", sorted(unknown)[0])
    new = {k: changes.get(k, getattr(row, k)) for k in EDITABLE}
    try:
        meta = TrialMetadata(kind=new["kind"], controller=new["controller"], speed_mps=new["speed_mps"],
                             frequency_hz=new["frequency_hz"], source="edited")
    except ValueError as exc:
        raise Invalid(str(exc), str(exc).split(":", 1)[0], "Invalid trial metadata") from None
    if meta.kind == "sine" and meta.frequency_hz is None:
        raise Invalid("a sine trial needs its frequency (Hz)", "frequency_hz", "Invalid trial metadata")
    old = {k: getattr(row, k) for k in EDITABLE if k in changes and getattr(row, k) != new[k]}
    if not old:
        return row
    for k in old:
        setattr(row, k, new[k])
    # the stored description follows the edit, so every later read (analysis, diagnosis) uses it
    row.meta = {**(row.meta or {}), "metadata": meta.as_dict()}
    db.add(AuditEvent(user_id=user_id, action="trial_changed", entity="trial", entity_id=trial_id,
                      detail={"old": old, "new": {k: new[k] for k in old}}))
    db.commit()
    return row


def archive_trial(db: Session, trial_id: int, archived: bool, user_id: int | None, reason: str = "") -> StoredTrial:
    """Archive (hide from pickers and review plots) or restore a trial; nothing is deleted."""
    row = get_trial(db, trial_id)
    if (row.archived_at is not None) == archived:
        raise Conflict(f"trial {trial_id} is {'already' if archived else 'not'} archived", "trial_id")
    row.archived_at = utcnow() if archived else None
    db.add(AuditEvent(user_id=user_id, action="trial_archived" if archived else "trial_restored", entity="trial",
                      entity_id=trial_id, detail={"reason": reason}))
    db.commit()
    return row


def trial_history(db: Session, trial_id: int) -> list[AuditEvent]:
    """The audit events of a trial, oldest first (edits with their old values, archiving)."""
    get_trial(db, trial_id)
    return list(db.scalars(select(AuditEvent).where(AuditEvent.entity == "trial", AuditEvent.entity_id == trial_id)
                           .order_by(AuditEvent.id)))
