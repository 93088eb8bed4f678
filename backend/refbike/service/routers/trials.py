"""Trials: uploaded bytes kept verbatim with their sha256, parsed metadata, reviews, analyses."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, File, Form, Request, UploadFile
from fastapi.responses import Response
from sqlalchemy import select

from refbike.service.deps import Reader, SessionDep, SettingsDep, TrialsUser
from refbike.service.filenames import clean_filename, content_disposition
from refbike.service.heavy import run_heavy
from refbike.service.job_params import AnalysisParams
from refbike.service.job_queue import submit_job
from refbike.service.problems import Problem
from refbike.service.schemas import (
    AnalysisIn,
    AnalysisOut,
    ArchiveIn,
    IdPath,
    ReviewIn,
    ReviewOut,
    TrialEventOut,
    TrialGainTableIn,
    TrialGainTableOut,
    TrialOut,
    TrialPatch,
)
from refbike.service.serializers import analysis_out, review_out, trial_out
from refbike.service.trial_gain_table import tag_trial, trial_gain_table
from refbike.service.trial_store import archive_trial, edit_trial, store_trial, trial_history
from refbike.service.trial_store import get_trial as load_trial
from refbike.store.models import Analysis, StoredTrial, TrialReview
from refbike.store.repositories import NotFound

router = APIRouter(tags=["trials"])


@router.get("/trials", response_model=list[TrialOut], summary="List trials")
def list_trials(_: Reader, db: SessionDep) -> list[dict]:
    return [trial_out(t) for t in db.scalars(select(StoredTrial).order_by(StoredTrial.id))]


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
    filename = clean_filename(file.filename)
    row = await run_heavy(store_trial, db, content, filename, user.id, kind=kind, controller=controller,
                          speed_mps=speed_mps, frequency_hz=frequency_hz)  # parsing takes seconds: off the loop
    return trial_out(row)


@router.get("/trials/{trial_id}", response_model=TrialOut, summary="One trial")
def get_trial(trial_id: IdPath, _: Reader, db: SessionDep) -> dict:
    return trial_out(load_trial(db, trial_id))


@router.patch("/trials/{trial_id}", response_model=TrialOut, summary="Correct a trial's metadata (old values kept in the audit log)")
def patch_trial(trial_id: IdPath, body: TrialPatch, user: TrialsUser, db: SessionDep) -> dict:
    changes = {k: getattr(body, k) for k in body.model_fields_set}
    if changes.get("notes", "") is None:
        changes["notes"] = ""
    return trial_out(edit_trial(db, trial_id, changes, user.id))


@router.post("/trials/{trial_id}/archive", response_model=TrialOut, summary="Archive a trial (hidden from pickers; never deleted)")
def archive(trial_id: IdPath, body: ArchiveIn, user: TrialsUser, db: SessionDep) -> dict:
    return trial_out(archive_trial(db, trial_id, True, user.id, body.reason))


@router.post("/trials/{trial_id}/restore", response_model=TrialOut, summary="Bring an archived trial back")
def restore(trial_id: IdPath, body: ArchiveIn, user: TrialsUser, db: SessionDep) -> dict:
    return trial_out(archive_trial(db, trial_id, False, user.id, body.reason))


@router.get("/trials/{trial_id}/history", response_model=list[TrialEventOut], summary="Edits and archiving of a trial, oldest first")
def history(trial_id: IdPath, _: Reader, db: SessionDep) -> list[dict]:
    return [{"id": e.id, "at": e.at, "user_id": e.user_id, "action": e.action, "detail": e.detail} for e in trial_history(db, trial_id)]


@router.get("/trials/{trial_id}/content", summary="The uploaded bytes, verbatim",
            responses={200: {"content": {"application/octet-stream": {}}}})
def get_content(trial_id: IdPath, _: Reader, db: SessionDep) -> Response:
    row = load_trial(db, trial_id)
    return Response(row.content, media_type="application/octet-stream",
                    headers={"Content-Disposition": content_disposition(row.filename), "ETag": f'"{row.sha256}"',
                             "X-Content-SHA256": row.sha256})


@router.post("/trials/{trial_id}/reviews", response_model=ReviewOut, status_code=201, summary="Review a trial")
def review(trial_id: IdPath, body: ReviewIn, user: TrialsUser, db: SessionDep) -> dict:
    row = load_trial(db, trial_id)
    rev = TrialReview(trial_id=trial_id, status=body.status, comment=body.comment, created_by=user.id)
    db.add(rev)
    row.review_status = body.status
    db.commit()
    return review_out(rev)


@router.get("/trials/{trial_id}/reviews", response_model=list[ReviewOut], summary="Every review of a trial, oldest first")
def list_reviews(trial_id: IdPath, _: Reader, db: SessionDep) -> list[dict]:
    load_trial(db, trial_id)
    return [review_out(r) for r in db.scalars(select(TrialReview).where(TrialReview.trial_id == trial_id).order_by(TrialReview.id))]


@router.post("/trials/{trial_id}/analyses", response_model=AnalysisOut, status_code=202,
             summary="Analyse a trial (weave fit or Bode gains) as a background job")
def analyse(trial_id: IdPath, body: AnalysisIn, user: TrialsUser, db: SessionDep) -> dict:
    load_trial(db, trial_id)
    job = submit_job(db, "analysis", AnalysisParams(trial_id=trial_id, **body.params.model_dump()), user.id)
    row = Analysis(trial_id=trial_id, job_id=job.id, params=body.params.model_dump(mode="json"), created_by=user.id)
    db.add(row)
    db.commit()
    return analysis_out(db.get(Analysis, row.id))


@router.get("/trials/{trial_id}/analyses", response_model=list[AnalysisOut], summary="Analyses of a trial")
def list_analyses(trial_id: IdPath, _: Reader, db: SessionDep) -> list[dict]:
    load_trial(db, trial_id)
    return [analysis_out(a) for a in db.scalars(select(Analysis).where(Analysis.trial_id == trial_id).order_by(Analysis.id))]


@router.get("/analyses/{analysis_id}", response_model=AnalysisOut, summary="One analysis with its job")
def get_analysis(analysis_id: IdPath, _: Reader, db: SessionDep) -> dict:
    row = db.get(Analysis, analysis_id)
    if row is None:
        raise NotFound(f"no analysis {analysis_id}", "analysis_id")
    return analysis_out(row)


@router.get("/trials/{trial_id}/gain-table", response_model=TrialGainTableOut,
            summary="The gain table that was on the bike for the trial: as the bridge recorded it, or as a person tagged it")
def get_trial_gain_table(trial_id: IdPath, _: Reader, db: SessionDep) -> dict:
    return trial_gain_table(db, trial_id)


@router.put("/trials/{trial_id}/gain-table", response_model=TrialGainTableOut,
            summary="Tag an uploaded trial with the gain table that was on the bike (null: none); a recorded trial keeps "
                    "the bridge's record (409)")
def put_trial_gain_table(trial_id: IdPath, body: TrialGainTableIn, user: TrialsUser, db: SessionDep) -> dict:
    return tag_trial(db, trial_id, body.gain_table_id, body.comment, user.id)
