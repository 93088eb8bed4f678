"""Stored rows -> JSON-ready dicts matching :mod:`refbike.service.schemas`."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from refbike.service.encoding import plain, shown
from refbike.service.problems import Problem
from refbike.store.models import (
    Analysis,
    ApiToken,
    Bicycle,
    BicycleRevision,
    Design,
    DesignRevision,
    Device,
    DiagnosisRun,
    Job,
    Push,
    StoredGainTable,
    StoredTrial,
    TrialReview,
    User,
)
from refbike.store.repositories import VersionConflict


def user_out(u: User) -> dict[str, Any]:
    return {"id": u.id, "username": u.username, "role": u.role, "active": u.active, "created_at": u.created_at}


def token_out(t: ApiToken, token: str | None = None) -> dict[str, Any]:
    return {"id": t.id, "name": t.name, "created_at": t.created_at, "expires_at": t.expires_at,
            "revoked_at": t.revoked_at, "token": token}


def bicycle_revision_out(r: BicycleRevision) -> dict[str, Any]:
    return {"bicycle_id": r.bicycle_id, "version": r.version, "document": r.document, "message": r.message,
            "restored_from": r.restored_from, "created_at": r.created_at, "created_by": r.created_by}


def bicycle_out(b: Bicycle, current: BicycleRevision | None = None) -> dict[str, Any]:
    return {"id": b.id, "name": b.name, "head_version": b.head_version, "created_at": b.created_at,
            "current": bicycle_revision_out(current) if current is not None else None}


def design_revision_out(r: DesignRevision) -> dict[str, Any]:
    return {"design_id": r.design_id, "version": r.version,
            "plant_revision": {"bicycle_id": r.plant_revision.bicycle_id, "version": r.plant_revision.version},
            "changes": r.changes, "dependent": r.dependent, "solve_at": r.solve_at, "status": r.status,
            "reference": r.reference, "dependent_values": r.dependent_values, "residual": r.residual,
            "feasible": r.feasible, "violations": r.violations, "message": r.message, "restored_from": r.restored_from,
            "created_at": r.created_at, "created_by": r.created_by}


def design_out(d: Design, current: DesignRevision | None = None) -> dict[str, Any]:
    return {"id": d.id, "name": d.name, "bicycle_id": d.bicycle_id, "head_version": d.head_version,
            "created_at": d.created_at, "current": design_revision_out(current) if current is not None else None}


def revision_out(r: Any) -> dict[str, Any]:
    """Either kind of revision (for 409 answers); timestamps as ISO text."""
    out = bicycle_revision_out(r) if isinstance(r, BicycleRevision) else design_revision_out(r) if isinstance(r, DesignRevision) else device_out(r)
    return plain(out)


def gain_table_out(g: StoredGainTable) -> dict[str, Any]:
    dr = g.design_revision
    return {"id": g.id, "name": g.name, "content_hash": g.content_hash,
            "design_revision": {"design_id": dr.design_id, "version": dr.version} if dr is not None else None,
            "speeds": g.speeds, "F_total": g.F_total, "G": g.G, "notes": g.notes, "created_at": g.created_at,
            "created_by": g.created_by, "compensation": g.compensation, "diagnosis_run_id": g.diagnosis_run_id}


def device_out(d: Device) -> dict[str, Any]:
    return {"id": d.id, "name": d.name, "serial_url": d.serial_url, "notes": d.notes, "version": d.version,
            "retired": d.retired, "created_at": d.created_at}


def push_out(p: Push, job_id: int | None = None, table_hash: str | None = None,
             safety: dict[str, Any] | None = None) -> dict[str, Any]:
    return {"id": p.id, "device_id": p.device_id, "gain_table_id": p.gain_table_id, "user_id": p.user_id,
            "created_at": p.created_at, "finished_at": p.finished_at, "outcome": p.outcome, "detail": p.detail,
            "job_id": job_id, "table_hash": table_hash, "safety": safety}


def trial_out(t: StoredTrial) -> dict[str, Any]:
    return {"id": t.id, "filename": t.filename, "sha256": t.sha256, "size": t.size, "kind": t.kind,
            "controller": t.controller, "speed_mps": t.speed_mps, "frequency_hz": t.frequency_hz, "meta": t.meta,
            "review_status": t.review_status, "created_at": t.created_at, "created_by": t.created_by,
            "notes": t.notes or "", "archived": t.archived_at is not None, "archived_at": t.archived_at}


def review_out(r: TrialReview) -> dict[str, Any]:
    return {"id": r.id, "trial_id": r.trial_id, "status": r.status, "comment": r.comment, "created_at": r.created_at,
            "created_by": r.created_by}


def job_out(j: Job | None) -> dict[str, Any] | None:
    if j is None:
        return None
    return {"id": j.id, "kind": j.kind, "params": shown(j.params or {}), "status": j.status, "progress": j.progress,
            "message": j.message, "cancel_requested": j.cancel_requested, "result": shown(j.result), "error": shown(j.error),
            "created_at": j.created_at, "started_at": j.started_at, "finished_at": j.finished_at,
            "created_by": j.created_by}


def analysis_out(a: Analysis) -> dict[str, Any]:
    return {"id": a.id, "trial_id": a.trial_id, "params": shown(a.params or {}), "created_at": a.created_at, "job": job_out(a.job)}


def diagnosis_out(d: DiagnosisRun) -> dict[str, Any]:
    dr = d.design_revision
    return {"id": d.id, "trial_ids": d.trial_ids,
            "design_revision": {"design_id": dr.design_id, "version": dr.version} if dr is not None else None,
            "created_at": d.created_at, "job": job_out(d.job)}


def conflict_problem(exc: VersionConflict) -> Problem:
    """A 409 problem carrying the current revision (built while its session is still open)."""
    return Problem(409, "Version conflict", f"{exc}; merge your change into it and save again", "base_version",
                   current=revision_out(exc.current))


@contextmanager
def conflicts_as_problems() -> Iterator[None]:
    try:
        yield
    except VersionConflict as exc:
        raise conflict_problem(exc) from None
