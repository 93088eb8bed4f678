"""The ``analysis`` job: weave fit (impulse trial) or Bode gains (sine trial) of one stored trial."""

from __future__ import annotations

from typing import Any

from refbike.service.encoding import plain
from refbike.service.jobs.context import JobContext
from refbike.service.trial_analysis import build_windows, stored_windows
from refbike.service.trial_store import get_trial, read_trial
from refbike.trials.analysis import analyse_recording

__all__ = ["run"]


def run(ctx: JobContext) -> Any:
    """Analyse the trial over the windows a person kept (the newest stored row), else the detected ones."""
    with ctx.sessions() as db:
        trial = get_trial(db, ctx.params["trial_id"])
        rec = read_trial(trial)
        name = trial.filename
        kept = stored_windows(db, trial.id)
        kept_id, pairs = (kept.id, kept.windows) if kept is not None and kept.windows is not None else (None, None)
    ctx.progress(0.1, "segmenting and fitting")
    method = ctx.params.get("method", "default")
    wins = build_windows(rec, [(int(a), int(b)) for a, b in pairs]) if pairs is not None else None
    doc = analyse_recording(rec, wins, method=method, file=name).as_dict()
    return plain({**doc, "stored_windows_id": kept_id})
