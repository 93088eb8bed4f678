"""What follows a diagnosis run: its diagnosed model, checking it against trials, its compensated table."""

from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy import select

from refbike.service import diagnosis_model as svc
from refbike.service.deps import DesignerUser, Reader, SessionDep, TrialsUser
from refbike.service.errors import Invalid
from refbike.service.job_params import CompensateParams, ValidateParams
from refbike.service.job_queue import submit_job
from refbike.service.schemas import CompensateIn, DiagnosedModelOut, GainTableOut, IdPath, JobOut, ValidateIn
from refbike.service.serializers import gain_table_out, job_out
from refbike.store.models import Job, StoredGainTable, StoredTrial

router = APIRouter(prefix="/diagnosis-runs", tags=["jobs"])

NOT_READY = {409: {"description": "The run has not succeeded (queued, running, failed or cancelled): `detail` says which"}}


@router.get("/{run_id}/model", response_model=DiagnosedModelOut, responses=NOT_READY,
            summary="The run's diagnosed model: its effects with values and 95 % intervals, the design and plant it was "
                    "fitted against, the trials it used")
def get_model(run_id: IdPath, _: Reader, db: SessionDep) -> dict:
    return svc.model_document(svc.load_run(db, run_id))


@router.post("/{run_id}/validations", response_model=JobOut, status_code=202, responses=NOT_READY,
             summary="Check the run's model against other stored trials (background job; its result is the fit block "
                     "for the nominal and the diagnosed model)")
def create_validation(run_id: IdPath, body: ValidateIn, user: TrialsUser, db: SessionDep) -> dict:
    svc.run_diagnosed_model(svc.load_run(db, run_id))
    found = {t.id: t for t in db.scalars(select(StoredTrial).where(StoredTrial.id.in_(body.trial_ids)))}
    for i, tid in enumerate(body.trial_ids):
        t = found.get(tid)
        if t is None:
            raise Invalid(f"no trial {tid}", f"trial_ids.{i}")
        missing = [k for k in ("kind", "controller", "speed_mps") if getattr(t, k) is None]
        if missing:
            raise Invalid(f"trial {tid} ({t.filename}) has no {missing[0]}; set it on the trial first", f"trial_ids.{i}")
    job = submit_job(db, "validate", ValidateParams(run_id=run_id, trial_ids=body.trial_ids), user.id)
    db.commit()
    return job_out(job)


def _jobs(db, kind: str, run_id: int) -> list[dict]:
    """The run's jobs of ``kind``, newest first (the run is in the job's params: the database selects them)."""
    return [job_out(j) for j in db.scalars(select(Job).where(Job.kind == kind, Job.params["run_id"].as_integer() == run_id)
                                           .order_by(Job.id.desc()))]


@router.get("/{run_id}/validations", response_model=list[JobOut], summary="Validation jobs of the run, newest first")
def list_validations(run_id: IdPath, _: Reader, db: SessionDep) -> list[dict]:
    svc.load_run(db, run_id)
    return _jobs(db, "validate", run_id)


@router.post("/{run_id}/compensations", response_model=JobOut, status_code=202, responses=NOT_READY,
             summary="Design the compensated gain table of the run's model and store it as a new table tied to the run "
                     "(background job: the row designs take seconds; its result names the table)")
def create_compensation(run_id: IdPath, body: CompensateIn, user: DesignerUser, db: SessionDep) -> dict:
    run = svc.load_run(db, run_id)
    svc.run_diagnosed_model(run)
    svc.run_design(run)  # a design that no longer solves is refused now, not in the job
    job = submit_job(db, "compensate", CompensateParams(run_id=run_id, name=body.name, notes=body.notes), user.id)
    db.commit()
    return job_out(job)


@router.get("/{run_id}/compensations", response_model=list[JobOut], summary="Compensation jobs of the run, newest first")
def list_compensations(run_id: IdPath, _: Reader, db: SessionDep) -> list[dict]:
    svc.load_run(db, run_id)
    return _jobs(db, "compensate", run_id)


@router.get("/{run_id}/gain-tables", response_model=list[GainTableOut], summary="The compensated tables designed from the run")
def list_run_tables(run_id: IdPath, _: Reader, db: SessionDep) -> list[dict]:
    svc.load_run(db, run_id)
    return [gain_table_out(g) for g in db.scalars(select(StoredGainTable).where(StoredGainTable.diagnosis_run_id == run_id)
                                                  .order_by(StoredGainTable.id))]
