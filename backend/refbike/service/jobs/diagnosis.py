"""The ``diagnosis`` job: diagnose stored trials against a design's plant and matching (``refbike.diagnosis``)."""

from __future__ import annotations

import dataclasses
import json
import tempfile
from pathlib import Path
from typing import Any

from refbike.diagnosis.report import Cancelled, diagnose
from refbike.dynamics.controllers import THESIS_SIL
from refbike.sensitivity.runner import open_client
from refbike.service.design_loading import matching_of
from refbike.service.encoding import plain
from refbike.service.job_queue import temp_prefix
from refbike.service.jobs.context import JobCancelled, JobContext, JobFailed
from refbike.service.settings import Settings
from refbike.store.models import DesignRevision, StoredTrial
from refbike.trials.manifest import load_experiment

__all__ = ["run", "DEFAULT_SIL"]

#: the thesis's steer-into-lean controller (domain brief section 3)
DEFAULT_SIL = dataclasses.asdict(THESIS_SIL)


def run(ctx: JobContext) -> Any:
    """Write the trials and a manifest to a temporary folder, then run the diagnosis on it."""
    rev_id = ctx.params.get("design_revision_id")
    if rev_id is None:
        raise JobFailed("a diagnosis needs the design the trials were run with", "design_id")
    with tempfile.TemporaryDirectory(prefix=temp_prefix(ctx.job_id, ctx.sessions)) as tmp:
        folder = Path(tmp)
        trials = []
        with ctx.sessions() as db:
            rev = db.get(DesignRevision, rev_id)
            if rev is None:
                raise JobFailed(f"no design revision {rev_id}", "design_id")
            plant = dict(rev.plant_revision.document)
            matching = matching_of(rev)
            for tid in ctx.params["trial_ids"]:
                t = db.get(StoredTrial, tid)
                if t is None:
                    raise JobFailed(f"no trial {tid}", "trial_ids")
                missing = [k for k in ("kind", "controller", "speed_mps") if getattr(t, k) is None]
                if missing:
                    raise JobFailed(f"trial {tid} ({t.filename}) has no {missing[0]}; set it at upload", "trial_ids")
                name = f"{t.id:06d}_{t.filename}"
                (folder / name).write_bytes(t.content)
                entry = {"file": name, "kind": t.kind, "controller": t.controller, "speed_mps": t.speed_mps}
                if t.frequency_hz is not None:
                    entry["frequency_hz"] = t.frequency_hz
                trials.append(entry)
        manifest = {"plant": plant, "controller": {"sil": {**DEFAULT_SIL, **(ctx.params.get("sil") or {})}, "matching": matching},
                    "sample_rate_hz": 100, "trials": trials}
        (folder / "experiment.json").write_text(json.dumps(manifest))
        experiment = load_experiment(folder / "experiment.json")
        ctx.progress(0.02, f"diagnosing {len(trials)} trials")
        settings = ctx.settings or Settings()  # the cluster is the operator's, never the request's
        try:
            with open_client(settings.dask_scheduler, settings.dask_workers) as client:  # the studies' cluster
                report = diagnose(experiment, progress=ctx.progress, cancelled=ctx.cancelled, client=client)
        except Cancelled:
            raise JobCancelled() from None
    return plain(report)
