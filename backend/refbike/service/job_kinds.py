"""The kinds of background job: studies, gain-table pushes, trial analyses, diagnoses.

Each is a thin adapter from stored rows to the packages that do the work (``refbike.dynamics``,
``refbike.sensitivity``, ``refbike.trials``, ``refbike.diagnosis``, ``device_bridge``); results are
stored as plain JSON in the job row.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tempfile
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

from refbike.dynamics.controllers import THESIS_SIL
from refbike.dynamics.modes import eigen_sweep
from refbike.dynamics.parameters import REQUIRED_NAMES, parameter_set_from_dict
from refbike.service.jobs import JobCancelled, JobContext, JobFailed, job_kind
from refbike.store.models import Bicycle, BicycleRevision, DesignRevision, Device, GainTable, Push, Trial, User, utcnow

__all__ = ["plain", "sensitivity", "match_sensitivity", "push", "analysis", "diagnosis", "DEFAULT_SIL"]

#: the thesis's steer-into-lean controller (domain brief section 3)
DEFAULT_SIL = dataclasses.asdict(THESIS_SIL)


def plain(value: Any) -> Any:
    """JSON-ready copy: dataclasses, enums, numpy values and paths become plain values; NaN/inf None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (str, int, bool)) or value is None:
        return value
    if isinstance(value, Enum):
        return plain(value.value)
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, set)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, np.generic):
        return plain(value.item())
    if isinstance(value, complex):
        return [plain(value.real), plain(value.imag)]
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "to_dict"):
        return plain(value.to_dict())
    if hasattr(value, "as_dict"):
        return plain(value.as_dict())
    if dataclasses.is_dataclass(value):
        return plain(dataclasses.asdict(value))
    return str(value)


def _bicycle_document(ctx: JobContext) -> tuple[dict[str, Any], int]:
    p = ctx.params
    with ctx.sessions() as db:
        bike = db.get(Bicycle, p["bicycle_id"])
        if bike is None:
            raise JobFailed(f"no bicycle {p['bicycle_id']}", "bicycle_id")
        version = p.get("version") or bike.head_version
        rev = db.query(BicycleRevision).filter_by(bicycle_id=bike.id, version=version).one_or_none()
        if rev is None:
            raise JobFailed(f"bicycle {bike.id} has no version {version}", "version")
        return dict(rev.document), version


def _weave(values: dict[str, float], speeds: np.ndarray) -> np.ndarray:
    return eigen_sweep(parameter_set_from_dict({"parameters": values}), speeds, critical_speeds=False).modes["weave"]


@job_kind("sensitivity")
def sensitivity(ctx: JobContext) -> dict[str, Any]:
    """Normalised sensitivity p * d(weave eigenvalue)/dp of every parameter, by central differences."""
    doc, version = _bicycle_document(ctx)
    params = parameter_set_from_dict(doc)
    speeds = np.asarray(ctx.params.get("speeds") or [1, 2, 3, 4, 5, 6], dtype=float)
    if speeds.size > 1 and np.any(np.diff(speeds) <= 0):
        raise JobFailed("speeds must be strictly increasing", "speeds")
    step = float(ctx.params.get("relative_step", 1e-3))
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
    return {"bicycle_id": ctx.params["bicycle_id"], "version": version, "speeds": speeds.tolist(),
            "weave": [None if np.isnan(z) else [float(z.real), float(z.imag)] for z in _weave(base, speeds)],
            "sensitivity": out, "normalisation": "p * d(lambda)/dp, 1/s per unit relative change"}


@job_kind("match_sensitivity")
def match_sensitivity(ctx: JobContext) -> dict[str, Any]:
    """The one-at-a-time and Sobol studies of a model-matching design (``refbike.sensitivity``)."""
    from refbike.sensitivity.job import SensitivityOptionError, run_sensitivity_job
    from refbike.sensitivity.runner import StudyCancelled

    doc, version = _bicycle_document(ctx)
    try:
        result = run_sensitivity_job(doc, ctx.params.get("options") or None, ctx.progress, ctx.cancelled)
    except StudyCancelled:
        raise JobCancelled() from None
    except SensitivityOptionError as exc:
        raise JobFailed(str(exc), f"options.{getattr(exc, 'field', '')}".rstrip(".")) from None
    return plain({"bicycle_id": ctx.params["bicycle_id"], "version": version, **result})


@job_kind("push")
def push(ctx: JobContext) -> dict[str, Any]:
    """Stage, verify and activate a gain table on a device (``device_bridge.push``)."""
    from device_bridge.push import PushOutcome, push_table
    from device_bridge.table import GainTable as DeviceTable
    from device_bridge.transport import SerialTransport

    with ctx.sessions() as db:
        row = db.get(Push, ctx.params["push_id"])
        if row is None:
            raise JobFailed(f"no push {ctx.params['push_id']}", "push_id")
        device, table = db.get(Device, row.device_id), db.get(GainTable, row.gain_table_id)
        user = db.get(User, row.user_id) if row.user_id else None
        serial_url, who = device.serial_url, user.username if user else "refbike"
        speeds, F, G = table.speeds, table.F_total, table.G
    result: Any = None
    try:
        image = DeviceTable(np.asarray(speeds), np.asarray(F), np.asarray(G))
        with SerialTransport(serial_url) as transport:
            result = push_table(transport, image, who=who, progress=lambda p: ctx.progress(0.05 + 0.9 * p.fraction, p.stage))
        outcome = {PushOutcome.ACTIVATED: "succeeded", PushOutcome.UNCONFIRMED: "unconfirmed"}.get(result.outcome, "failed")
        detail = result.reason or f"activated, image crc {result.image_crc:#010x}"
    except JobCancelled:
        outcome, detail = "failed", "cancelled before the table was sent"
    except Exception as exc:  # a bad URL, a refused table or a dead port is an outcome to record
        outcome, detail = "failed", f"{type(exc).__name__}: {exc}"
    with ctx.sessions() as db:
        row = db.get(Push, ctx.params["push_id"])
        row.outcome, row.detail, row.finished_at = outcome, detail[:4000], utcnow()
        db.commit()
    report = {"push_id": ctx.params["push_id"], "outcome": outcome, "detail": detail, "result": plain(result)}
    if outcome == "failed":
        raise JobFailed(detail)
    return report


def _recording(trial: Trial) -> Any:
    from refbike.trials.reader import read_recording
    from refbike.trials.recording import TrialMetadata

    meta = TrialMetadata(kind=trial.kind, controller=trial.controller, speed_mps=trial.speed_mps,
                         frequency_hz=trial.frequency_hz, source="form")
    return read_recording(trial.content, metadata=meta, name=trial.filename)


@job_kind("analysis")
def analysis(ctx: JobContext) -> Any:
    """Weave fit (impulse trial) or Bode gains (sine trial) of one stored trial."""
    from refbike.service.routers.windows import build_windows, stored_windows
    from refbike.trials.analysis import analyse_recording

    with ctx.sessions() as db:
        trial = db.get(Trial, ctx.params["trial_id"])
        if trial is None:
            raise JobFailed(f"no trial {ctx.params['trial_id']}", "trial_id")
        rec = _recording(trial)
        name = trial.filename
        kept = stored_windows(db, trial.id)  # the windows a person adjusted win (newest row)
        kept_id, pairs = (kept.id, kept.windows) if kept is not None and kept.windows is not None else (None, None)
    ctx.progress(0.1, "segmenting and fitting")
    method = ctx.params.get("method", "default")
    wins = build_windows(rec, [(int(a), int(b)) for a, b in pairs]) if pairs is not None else None
    doc = analyse_recording(rec, wins, method=method, file=name).as_dict()
    return plain({**doc, "stored_windows_id": kept_id})


@job_kind("diagnosis")
def diagnosis(ctx: JobContext) -> Any:
    """Diagnose stored trials against a design's plant and matching (``refbike.diagnosis``)."""
    from refbike.diagnosis.report import Cancelled, diagnose
    from refbike.trials.manifest import load_experiment

    rev_id = ctx.params.get("design_revision_id")
    if rev_id is None:
        raise JobFailed("a diagnosis needs the design the trials were run with", "design_id")
    with tempfile.TemporaryDirectory(prefix="refbike-diagnosis-") as tmp:
        folder = Path(tmp)
        trials = []
        with ctx.sessions() as db:
            rev = db.get(DesignRevision, rev_id)
            plant = dict(rev.plant_revision.document)
            matching = {"changed": rev.changes, "dependent": rev.dependent, "solve_at": rev.solve_at}
            for tid in ctx.params["trial_ids"]:
                t = db.get(Trial, tid)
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
        try:
            report = diagnose(experiment, progress=ctx.progress, cancelled=ctx.cancelled)
        except Cancelled:
            raise JobCancelled() from None
    return plain(report)

from refbike.service import recording as _recording_kind  # noqa: E402,F401  (registers the ``record`` kind)
