"""Trials: uploaded bytes kept verbatim with their sha256, parsed metadata, reviews, analyses."""

from __future__ import annotations

import hashlib
from typing import Annotated, Literal

from fastapi import APIRouter, File, Form, Request, UploadFile
from fastapi.responses import Response
from sqlalchemy import select

from refbike.service.deps import Reader, SessionDep, SettingsDep, TrialsUser
from refbike.service.jobs import submit_job
from refbike.service.problems import Problem
from refbike.service.schemas import AnalysisIn, AnalysisOut, ReviewIn, ReviewOut, TrialOut, IdPath
from refbike.service.serializers import analysis_out, review_out, trial_out
from refbike.store.models import Analysis, Trial, TrialReview

router = APIRouter(tags=["trials"])


def parse_trial(content: bytes, filename: str, kind: str | None, controller: str | None, speed_mps: float | None,
                frequency_hz: float | None) -> dict:
    """Parsed metadata of a recording (refused with a problem naming the line and column at fault)."""
    from refbike.trials.errors import RecordingError
    from refbike.trials.reader import read_recording
    from refbike.trials.recording import TrialMetadata

    try:
        form = TrialMetadata(kind=kind, controller=controller, speed_mps=speed_mps, frequency_hz=frequency_hz,
                             source="form" if any(v is not None for v in (kind, controller, speed_mps, frequency_hz)) else "")
    except ValueError as exc:
        field = str(exc).split(":", 1)[0]
        raise Problem(422, "Invalid trial metadata", str(exc), field) from None
    try:
        rec = read_recording(content, metadata=form, name=filename)
    except RecordingError as exc:
        where = "file" if exc.line is None else f"file:line {exc.line}" + (f", column {exc.column}" if exc.column else "")
        raise Problem(422, "Recording refused", str(exc), where) from None
    return {"metadata": rec.metadata.as_dict(), "columns": list(rec.names), "rows": int(rec.n_rows),
            "sample_rate_hz": float(rec.sample_rate_hz), "duration_s": float(rec.n_rows / rec.sample_rate_hz)}


def _trial(db, trial_id: int) -> Trial:
    row = db.get(Trial, trial_id)
    if row is None:
        raise Problem(404, "Not found", f"no trial {trial_id}", "trial_id")
    return row


@router.get("/trials", response_model=list[TrialOut], summary="List trials")
def list_trials(_: Reader, db: SessionDep) -> list[dict]:
    return [trial_out(t) for t in db.scalars(select(Trial).order_by(Trial.id))]


@router.post("/trials", response_model=TrialOut, status_code=201,
             summary="Upload a recording (Teensy log or RefBike CSV); the bytes are kept verbatim",
             responses={409: {"description": "These exact bytes are already stored (see `detail`)"}})
async def upload_trial(
    request: Request, user: TrialsUser, db: SessionDep, settings: SettingsDep,
    file: Annotated[UploadFile, File(description="the recording")],
    kind: Annotated[Literal["impulse", "sine"] | None, Form()] = None,
    controller: Annotated[Literal["sil", "mm"] | None, Form()] = None,
    speed_mps: Annotated[float | None, Form(gt=0, le=50)] = None,
    frequency_hz: Annotated[float | None, Form(gt=0, le=100)] = None,
) -> dict:
    content = await file.read(settings.max_upload_bytes + 1)
    if len(content) > settings.max_upload_bytes:
        raise Problem(413, "Payload too large", f"trial files are limited to {settings.max_upload_bytes} bytes", "file")
    if not content:
        raise Problem(422, "Recording refused", "the file is empty", "file")
    filename = (file.filename or "upload.log").replace("\\", "/").rsplit("/", 1)[-1][:500]
    digest = hashlib.sha256(content).hexdigest()
    existing = db.scalar(select(Trial.id).where(Trial.sha256 == digest))
    if existing is not None:
        raise Problem(409, "Conflict", f"these bytes are already stored as trial {existing}", "file")
    meta = parse_trial(content, filename, kind, controller, speed_mps, frequency_hz)
    m = meta["metadata"]
    row = Trial(filename=filename, content=content, sha256=digest, size=len(content), kind=m["kind"],
                controller=m["controller"], speed_mps=m["speed_mps"], frequency_hz=m["frequency_hz"], meta=meta,
                review_status="pending", created_by=user.id)
    db.add(row)
    db.commit()
    return trial_out(row)


@router.get("/trials/{trial_id}", response_model=TrialOut, summary="One trial")
def get_trial(trial_id: IdPath, _: Reader, db: SessionDep) -> dict:
    return trial_out(_trial(db, trial_id))


@router.get("/trials/{trial_id}/content", summary="The uploaded bytes, verbatim",
            responses={200: {"content": {"application/octet-stream": {}}}})
def get_content(trial_id: IdPath, _: Reader, db: SessionDep) -> Response:
    row = _trial(db, trial_id)
    return Response(row.content, media_type="application/octet-stream",
                    headers={"Content-Disposition": f'attachment; filename="{row.filename}"', "ETag": f'"{row.sha256}"',
                             "X-Content-SHA256": row.sha256})


@router.post("/trials/{trial_id}/reviews", response_model=ReviewOut, status_code=201, summary="Review a trial")
def review(trial_id: IdPath, body: ReviewIn, user: TrialsUser, db: SessionDep) -> dict:
    row = _trial(db, trial_id)
    rev = TrialReview(trial_id=trial_id, status=body.status, comment=body.comment, created_by=user.id)
    db.add(rev)
    row.review_status = body.status
    db.commit()
    return review_out(rev)


@router.get("/trials/{trial_id}/reviews", response_model=list[ReviewOut], summary="Every review of a trial, oldest first")
def list_reviews(trial_id: IdPath, _: Reader, db: SessionDep) -> list[dict]:
    _trial(db, trial_id)
    return [review_out(r) for r in db.scalars(select(TrialReview).where(TrialReview.trial_id == trial_id).order_by(TrialReview.id))]


@router.post("/trials/{trial_id}/analyses", response_model=AnalysisOut, status_code=202,
             summary="Analyse a trial (weave fit or Bode gains) as a background job")
def analyse(trial_id: IdPath, body: AnalysisIn, user: TrialsUser, db: SessionDep) -> dict:
    _trial(db, trial_id)
    job = submit_job(db, "analysis", {"trial_id": trial_id, **body.params}, user.id)
    row = Analysis(trial_id=trial_id, job_id=job.id, params=body.params, created_by=user.id)
    db.add(row)
    db.commit()
    return analysis_out(db.get(Analysis, row.id))


@router.get("/trials/{trial_id}/analyses", response_model=list[AnalysisOut], summary="Analyses of a trial")
def list_analyses(trial_id: IdPath, _: Reader, db: SessionDep) -> list[dict]:
    _trial(db, trial_id)
    return [analysis_out(a) for a in db.scalars(select(Analysis).where(Analysis.trial_id == trial_id).order_by(Analysis.id))]


@router.get("/analyses/{analysis_id}", response_model=AnalysisOut, summary="One analysis with its job")
def get_analysis(analysis_id: IdPath, _: Reader, db: SessionDep) -> dict:
    row = db.get(Analysis, analysis_id)
    if row is None:
        raise Problem(404, "Not found", f"no analysis {analysis_id}", "analysis_id")
    return analysis_out(row)
