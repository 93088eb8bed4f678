"""Background jobs (status, progress, cancel) and diagnosis runs."""

from __future__ import annotations

from fastapi import APIRouter, Query
from sqlalchemy import select

from refbike.service.auth import allowed
from refbike.service.deps import CurrentUser, DesignerUser, Reader, SessionDep, TrialsUser
from refbike.service.job_params import DiagnosisParams
from refbike.service.job_queue import cancel_job as cancel
from refbike.service.job_queue import get_job as load_job
from refbike.service.job_queue import submit_job
from refbike.service.problems import Problem
from refbike.service.schemas import DiagnosisIn, DiagnosisOut, IdPath, JobIn, JobOut
from refbike.service.serializers import diagnosis_out, job_out
from refbike.store import repositories as repo
from refbike.store.models import DiagnosisRun, Job, StoredTrial
from refbike.store.repositories import NotFound

router = APIRouter(tags=["jobs"])


@router.get("/jobs", response_model=list[JobOut], summary="Jobs, newest first")
def list_jobs(_: Reader, db: SessionDep, status: str | None = Query(default=None, max_length=16),
              limit: int = Query(default=100, ge=1, le=1000)) -> list[dict]:
    query = select(Job).order_by(Job.id.desc()).limit(max(1, min(limit, 1000)))
    if status:
        query = query.where(Job.status == status)
    return [job_out(j) for j in db.scalars(query)]


@router.post("/jobs", response_model=JobOut, status_code=202,
             summary="Start a study: `sensitivity` (weave vs each parameter) or `match_sensitivity` (OAT + Sobol of a design)")
def create_job(body: JobIn, user: DesignerUser, db: SessionDep) -> dict:
    repo.bicycle_revision(db, body.params.bicycle_id, body.params.version)
    job = submit_job(db, body.kind, body.params, user.id)
    db.commit()
    return job_out(job)


@router.get("/jobs/{job_id}", response_model=JobOut, summary="One job: status, progress, result")
def get_job(job_id: IdPath, _: Reader, db: SessionDep) -> dict:
    return job_out(load_job(db, job_id))


@router.post("/jobs/{job_id}/cancel", response_model=JobOut, summary="Cancel a job (its creator or an admin)")
def cancel_job(job_id: IdPath, user: CurrentUser, db: SessionDep) -> dict:
    job = load_job(db, job_id)
    if job.created_by != user.id and not allowed(user.role, "admin"):
        raise Problem(403, "Forbidden", "only the job's creator or an admin may cancel it")
    return job_out(cancel(db, job))


@router.post("/diagnosis-runs", response_model=DiagnosisOut, status_code=202, summary="Diagnose trials against a design (background job)")
def create_diagnosis(body: DiagnosisIn, user: TrialsUser, db: SessionDep) -> dict:
    missing = sorted(set(body.trial_ids) - set(db.scalars(select(StoredTrial.id).where(StoredTrial.id.in_(body.trial_ids)))))
    if missing:
        raise Problem(422, "Invalid request", f"no trial {missing[0]}", "trial_ids")
    rev_id = repo.design_revision(db, body.design_id, body.design_version).id
    params = DiagnosisParams(trial_ids=body.trial_ids, design_revision_id=rev_id, sil=body.sil)
    job = submit_job(db, "diagnosis", params, user.id)
    run = DiagnosisRun(design_revision_id=rev_id, trial_ids=list(body.trial_ids), job_id=job.id, created_by=user.id)
    db.add(run)
    db.commit()
    return diagnosis_out(db.get(DiagnosisRun, run.id))


@router.get("/diagnosis-runs", response_model=list[DiagnosisOut], summary="Diagnosis runs, newest first")
def list_diagnoses(_: Reader, db: SessionDep) -> list[dict]:
    return [diagnosis_out(d) for d in db.scalars(select(DiagnosisRun).order_by(DiagnosisRun.id.desc()))]


@router.get("/diagnosis-runs/{run_id}", response_model=DiagnosisOut, summary="One diagnosis run with its job (the report is its result)")
def get_diagnosis(run_id: IdPath, _: Reader, db: SessionDep) -> dict:
    row = db.get(DiagnosisRun, run_id)
    if row is None:
        raise NotFound(f"no diagnosis run {run_id}", "run_id")
    return diagnosis_out(row)
