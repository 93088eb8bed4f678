"""The kinds of background job: sensitivity studies, gain-table pushes, trial analyses, diagnoses.

Analyses, diagnoses and pushes call into packages other engineers are writing
(``refbike.trials``, ``refbike.diagnosis``, ``device_bridge``); until their entry points exist the
job fails (or, for a push, records ``not_sent``) with a message that says so.
"""

from __future__ import annotations

import importlib
from typing import Any, Callable

import numpy as np

from refbike.dynamics.modes import eigen_sweep
from refbike.dynamics.parameters import REQUIRED_NAMES, parameter_set_from_dict
from refbike.service.jobs import JobContext, JobFailed, job_kind
from refbike.store.models import BicycleRevision, Bicycle, DesignRevision, GainTable, Push, Trial, Device, utcnow

__all__ = ["sensitivity", "push", "analysis", "diagnosis", "find_entry_point"]


def find_entry_point(candidates: list[tuple[str, str]]) -> Callable[..., Any] | None:
    """The first ``module:function`` of ``candidates`` that exists."""
    for module, name in candidates:
        try:
            mod = importlib.import_module(module)
        except ImportError:
            continue
        fn = getattr(mod, name, None)
        if callable(fn):
            return fn
    return None


def _weave(values: dict[str, float], speeds: np.ndarray) -> np.ndarray:
    return eigen_sweep(parameter_set_from_dict({"parameters": values}), speeds, critical_speeds=False).modes["weave"]


@job_kind("sensitivity")
def sensitivity(ctx: JobContext) -> dict[str, Any]:
    """Normalised sensitivity p * d(weave eigenvalue)/dp of every parameter, by central differences."""
    p = ctx.params
    with ctx.sessions() as db:
        bike = db.get(Bicycle, p["bicycle_id"])
        if bike is None:
            raise JobFailed(f"no bicycle {p['bicycle_id']}", "bicycle_id")
        version = p.get("version") or bike.head_version
        rev = db.query(BicycleRevision).filter_by(bicycle_id=bike.id, version=version).one_or_none()
        if rev is None:
            raise JobFailed(f"bicycle {bike.id} has no version {version}", "version")
        doc = rev.document
    params = parameter_set_from_dict(doc)
    speeds = np.asarray(p.get("speeds") or [1, 2, 3, 4, 5, 6], dtype=float)
    if speeds.size > 1 and np.any(np.diff(speeds) <= 0):
        raise JobFailed("speeds must be strictly increasing", "speeds")
    step = float(p.get("relative_step", 1e-3))
    base = dict(params.values)
    names = [n for n in REQUIRED_NAMES if n != "g"]
    out: dict[str, Any] = {}
    for i, name in enumerate(names):
        ctx.progress(i / len(names), f"parameter {name} ({i + 1}/{len(names)})")
        value = base[name]
        h = step * (abs(value) if value != 0 else 1.0)
        try:
            up = _weave({**base, name: value + h}, speeds)
            down = _weave({**base, name: value - h}, speeds)
        except ValueError:  # the perturbation left the valid range
            out[name] = None
            continue
        d = (up - down) / (2 * h) * (value if value != 0 else 1.0)
        out[name] = {"d_real": [None if np.isnan(z) else float(z.real) for z in d],
                     "d_imag": [None if np.isnan(z) else float(z.imag) for z in d]}
    ctx.progress(1.0, "done")
    return {"bicycle_id": p["bicycle_id"], "version": version, "speeds": speeds.tolist(),
            "weave": [None if np.isnan(z) else [float(z.real), float(z.imag)] for z in _weave(base, speeds)],
            "sensitivity": out, "normalisation": "p * d(lambda)/dp, 1/s per unit relative change"}


#: where the gain-table push lives once the device bridge provides it
PUSH_ENTRY_POINTS = [("device_bridge.push", "push_gain_table")]


@job_kind("push")
def push(ctx: JobContext) -> dict[str, Any]:
    with ctx.sessions() as db:
        row = db.get(Push, ctx.params["push_id"])
        if row is None:
            raise JobFailed(f"no push {ctx.params['push_id']}", "push_id")
        device, table = db.get(Device, row.device_id), db.get(GainTable, row.gain_table_id)
        payload = {"speeds": table.speeds, "F_total": table.F_total, "G": table.G, "content_hash": table.content_hash}
        serial_url = device.serial_url
    fn = find_entry_point(PUSH_ENTRY_POINTS)
    if fn is None:
        outcome, detail = "not_sent", "no device bridge push is installed (device_bridge.push.push_gain_table)"
    else:
        ctx.progress(0.1, f"pushing to {serial_url}")
        try:
            result = fn(serial_url, payload)
            outcome, detail = "succeeded", str(result or "acknowledged")
        except Exception as exc:  # every transport or device fault is an outcome to record
            outcome, detail = "failed", f"{type(exc).__name__}: {exc}"
    with ctx.sessions() as db:
        row = db.get(Push, ctx.params["push_id"])
        row.outcome, row.detail, row.finished_at = outcome, detail, utcnow()
        db.commit()
    if outcome == "failed":
        raise JobFailed(detail)
    return {"push_id": ctx.params["push_id"], "outcome": outcome, "detail": detail}


ANALYSIS_ENTRY_POINTS = [("refbike.trials.analysis", "analyze_recording"), ("refbike.trials", "analyze_recording")]
DIAGNOSIS_ENTRY_POINTS = [("refbike.diagnosis.report", "diagnose_recordings"), ("refbike.diagnosis", "diagnose_recordings")]


def _recording(db: Any, trial: Trial) -> Any:
    from refbike.trials.reader import read_recording
    from refbike.trials.recording import TrialMetadata

    meta = TrialMetadata(kind=trial.kind, controller=trial.controller, speed_mps=trial.speed_mps,
                         frequency_hz=trial.frequency_hz, source="form")
    return read_recording(trial.content, metadata=meta, name=trial.filename)


@job_kind("analysis")
def analysis(ctx: JobContext) -> Any:
    fn = find_entry_point(ANALYSIS_ENTRY_POINTS)
    if fn is None:
        raise JobFailed("trial analysis is not available yet (refbike.trials.analysis.analyze_recording)")
    with ctx.sessions() as db:
        trial = db.get(Trial, ctx.params["trial_id"])
        if trial is None:
            raise JobFailed(f"no trial {ctx.params['trial_id']}", "trial_id")
        rec = _recording(db, trial)
    ctx.progress(0.2, "fitting")
    return fn(rec, **{k: v for k, v in ctx.params.items() if k != "trial_id"})


@job_kind("diagnosis")
def diagnosis(ctx: JobContext) -> Any:
    fn = find_entry_point(DIAGNOSIS_ENTRY_POINTS)
    if fn is None:
        raise JobFailed("the diagnosis engine is not available yet (refbike.diagnosis.diagnose_recordings)")
    with ctx.sessions() as db:
        recs = [_recording(db, db.get(Trial, t)) for t in ctx.params["trial_ids"]]
        plant = reference = None
        rev_id = ctx.params.get("design_revision_id")
        if rev_id is not None:
            rev = db.get(DesignRevision, rev_id)
            plant, reference = rev.plant_revision.document, rev.reference
    ctx.progress(0.1, f"diagnosing {len(recs)} recordings")
    return fn(recs, plant=plant, reference=reference, progress=ctx.progress)
