"""The ``validate`` job: a diagnosis run's model predicting other stored trials (``refbike.diagnosis.validate``)."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from refbike.diagnosis.validate import validate
from refbike.service.diagnosis_model import load_run, succeeded_report
from refbike.service.encoding import plain
from refbike.service.errors import ServiceError
from refbike.service.job_queue import temp_prefix
from refbike.service.jobs.context import JobContext, JobFailed
from refbike.service.jobs.experiment import write_experiment

__all__ = ["run"]


def run(ctx: JobContext) -> dict[str, Any]:
    """The fit block (nominal and the run's best model) on the job's trials, as :func:`validate` gives it,
    with the run and the trials it was checked against."""
    run_id, trial_ids = ctx.params["run_id"], list(ctx.params["trial_ids"])
    with ctx.sessions() as db:
        try:
            run = load_run(db, run_id)
            report = succeeded_report(run)
        except ServiceError as exc:
            raise JobFailed(str(exc), exc.field) from None
        rev_id = run.design_revision_id
        sil = (run.job.params or {}).get("sil")
    ctx.progress(0.05, f"analysing {len(trial_ids)} trials")
    with tempfile.TemporaryDirectory(prefix=temp_prefix(ctx.job_id, ctx.sessions)) as tmp:
        experiment = write_experiment(ctx, Path(tmp), rev_id, trial_ids, sil)
        ctx.progress(0.3, "predicting the trials with the nominal and the diagnosed model")
        try:
            out = validate(experiment, report)
        except ValueError as exc:
            raise JobFailed(str(exc), "trial_ids") from None
    return plain({"run_id": run_id, "trial_ids": trial_ids, "fitted_on": list(run.trial_ids), **out})
