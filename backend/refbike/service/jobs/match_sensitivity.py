"""The ``match_sensitivity`` job: one-at-a-time and Sobol studies of a model-matching design (on Dask)."""

from __future__ import annotations

from typing import Any

from refbike.sensitivity.job import SensitivityOptionError, run_sensitivity_job
from refbike.sensitivity.runner import StudyCancelled
from refbike.service.encoding import plain
from refbike.service.jobs.context import JobCancelled, JobContext, JobFailed
from refbike.service.jobs.sensitivity import bicycle_document
from refbike.service.settings import Settings

__all__ = ["run"]


def run(ctx: JobContext) -> dict[str, Any]:
    """The studies of ``refbike.sensitivity.job.run_sensitivity_job`` for the job's bicycle revision."""
    doc, version = bicycle_document(ctx)
    settings = ctx.settings or Settings()  # the cluster is the operator's, never the request's
    try:
        result = run_sensitivity_job(doc, ctx.params.get("options") or None, ctx.progress, ctx.cancelled,
                                     scheduler=settings.dask_scheduler, n_workers=settings.dask_workers)
    except StudyCancelled:
        raise JobCancelled() from None
    except SensitivityOptionError as exc:
        raise JobFailed(str(exc), f"options.{getattr(exc, 'field', '') or ''}".rstrip(".")) from None
    return plain({"bicycle_id": ctx.params["bicycle_id"], "version": version, **result})
