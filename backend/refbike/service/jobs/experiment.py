"""Stored trials written out as an experiment (trial files and a manifest) for the diagnosis numerics."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from refbike.dynamics.controllers import THESIS_SIL
from refbike.service.design_loading import matching_of
from refbike.service.jobs.context import JobContext, JobFailed
from refbike.store.models import DesignRevision, StoredTrial
from refbike.trials.manifest import Experiment, load_experiment

__all__ = ["DEFAULT_SIL", "write_experiment"]

#: the thesis's steer-into-lean controller (domain brief section 3)
DEFAULT_SIL = dataclasses.asdict(THESIS_SIL)


def write_experiment(ctx: JobContext, folder: Path, rev_id: int, trial_ids: Sequence[int], sil: dict[str, Any] | None,
                     field: str = "trial_ids") -> Experiment:
    """Write ``trial_ids`` and a manifest (the revision's plant and matching, ``sil``, 100 Hz) to ``folder``.

    Raises
    ------
    JobFailed
        A missing revision or trial, or a trial without its kind, controller or speed.
    """
    trials = []
    with ctx.sessions() as db:
        rev = db.get(DesignRevision, rev_id)
        if rev is None:
            raise JobFailed(f"no design revision {rev_id}", "design_id")
        plant = dict(rev.plant_revision.document)
        matching = matching_of(rev)
        for tid in trial_ids:
            t = db.get(StoredTrial, tid)
            if t is None:
                raise JobFailed(f"no trial {tid}", field)
            missing = [k for k in ("kind", "controller", "speed_mps") if getattr(t, k) is None]
            if missing:
                raise JobFailed(f"trial {tid} ({t.filename}) has no {missing[0]}; set it at upload", field)
            name = f"{t.id:06d}_{t.filename}"
            (folder / name).write_bytes(t.content)
            entry = {"file": name, "kind": t.kind, "controller": t.controller, "speed_mps": t.speed_mps}
            if t.frequency_hz is not None:
                entry["frequency_hz"] = t.frequency_hz
            trials.append(entry)
    manifest = {"plant": plant, "controller": {"sil": {**DEFAULT_SIL, **(sil or {})}, "matching": matching},
                "sample_rate_hz": 100, "trials": trials}
    (folder / "experiment.json").write_text(json.dumps(manifest))
    return load_experiment(folder / "experiment.json")
