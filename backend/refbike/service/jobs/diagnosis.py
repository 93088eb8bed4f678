"""The ``diagnosis`` job: diagnose stored trials against a design's plant and matching (``refbike.diagnosis``)."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from refbike.diagnosis.report import Cancelled, diagnose
from refbike.sensitivity.runner import shared_client
from refbike.service.encoding import plain
from refbike.service.job_queue import temp_prefix
from refbike.service.jobs.context import JobCancelled, JobContext, JobFailed
from refbike.service.jobs.experiment import DEFAULT_SIL, write_experiment
from refbike.service.settings import Settings

__all__ = ["run", "DEFAULT_SIL"]


def run(ctx: JobContext) -> Any:
    """Write the trials and a manifest to a temporary folder, then run the diagnosis on it."""
    rev_id = ctx.params.get("design_revision_id")
    if rev_id is None:
        raise JobFailed("a diagnosis needs the design the trials were run with", "design_id")
    with tempfile.TemporaryDirectory(prefix=temp_prefix(ctx.job_id, ctx.sessions)) as tmp:
        experiment = write_experiment(ctx, Path(tmp), rev_id, ctx.params["trial_ids"], ctx.params.get("sil"))
        ctx.progress(0.02, f"diagnosing {len(experiment.trials)} trials")
        settings = ctx.settings or Settings()  # the cluster is the operator's, never the request's
        try:
            with shared_client(settings.dask_scheduler, settings.dask_workers) as client:  # the studies' cluster
                report = diagnose(experiment, progress=ctx.progress, cancelled=ctx.cancelled, client=client)
        except Cancelled:
            raise JobCancelled() from None
    return plain(report)
