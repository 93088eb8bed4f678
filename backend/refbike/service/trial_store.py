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
from refbike.store.models import StoredTrial
from refbike.trials.errors import RecordingError
from refbike.trials.reader import read_recording, scan_recording
from refbike.trials.recording import Recording, TrialMetadata

__all__ = ["get_trial", "parse_trial", "store_trial", "read_trial", "existing_trial_id"]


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
