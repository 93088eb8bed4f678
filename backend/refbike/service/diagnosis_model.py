"""A diagnosis run's diagnosed model as a stored object, and what later steps do with it.

A succeeded run's report ranks models; the best one (its effects with values and 95 % intervals)
is *the diagnosed model* of the run, fitted against the run's design revision (and so its plant
revision) from the run's trials. Later steps refer to it: checking it against other trials
(:func:`refbike.diagnosis.validate.validate`, in the ``validate`` job), the compensated table
(:func:`refbike.diagnosis.compensate.design_compensation`, in the ``compensate`` job) and the
push gate of that table (:func:`compensated_gate`). No HTTP types here.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from refbike.diagnosis.compensate import CompensationDesign, DiagnosedModel, diagnosed_model
from refbike.diagnosis.safety_models import check_compensated
from refbike.dynamics.controllers import THESIS_SIL, ModelMatching, SilController
from refbike.dynamics.gain_table import GainSchedule
from refbike.dynamics.safety import SafetyReport
from refbike.service.design_loading import solve_revision
from refbike.service.errors import Invalid, NotReady
from refbike.service.gain_table_store import compensation_record
from refbike.store.models import DiagnosisRun, StoredGainTable
from refbike.store.repositories import NotFound

__all__ = ["load_run", "succeeded_report", "run_sil", "run_design", "run_diagnosed_model", "model_document",
           "compensated_gate", "LOOP_RATE_HZ"]

#: the firmware's loop rate, Hz (the diagnosis manifests say 100 Hz)
LOOP_RATE_HZ = 100.0


def load_run(db: Session, run_id: int, field: str = "run_id") -> DiagnosisRun:
    row = db.get(DiagnosisRun, run_id)
    if row is None:
        raise NotFound(f"no diagnosis run {run_id}", field)
    return row


def succeeded_report(run: DiagnosisRun, field: str = "run_id") -> dict[str, Any]:
    """The report of a run whose job succeeded.

    Raises
    ------
    NotReady
        (409) naming the job's state when it has not succeeded (queued, running, failed, cancelled).
    Invalid
        When the run has no design revision or its report has no ranking.
    """
    job = run.job
    status = job.status if job is not None else "missing"
    if status != "succeeded":
        why = {"queued": "its job is queued", "running": "its job is still running",
               "failed": "its job failed", "cancelled": "its job was cancelled"}.get(status, f"its job is {status}")
        raise NotReady(f"diagnosis run {run.id} has not succeeded ({why}): there is no diagnosed model yet", field)
    if run.design_revision is None:
        raise Invalid(f"diagnosis run {run.id} names no design revision", field)
    report = job.result
    if not isinstance(report, dict) or not isinstance(report.get("ranking"), list) or not report["ranking"]:
        raise Invalid(f"diagnosis run {run.id}: its report has no ranking, so there is no diagnosed model", field)
    return report


def run_sil(run: DiagnosisRun) -> SilController:
    """The steer-into-lean controller the run's trials were diagnosed with (the thesis's unless given)."""
    given = ((run.job.params or {}).get("sil") if run.job is not None else None) or {}
    return SilController(float(given.get("v_avg", THESIS_SIL.v_avg)), float(given.get("k_low", THESIS_SIL.k_low)),
                         float(given.get("k_high", THESIS_SIL.k_high)))


def run_design(run: DiagnosisRun, field: str = "run_id") -> ModelMatching:
    """The run's design as the plain table runs it: nominal plant, solved reference, the run's SIL."""
    if run.design_revision is None:
        raise Invalid(f"diagnosis run {run.id} names no design revision", field)
    loaded = solve_revision(run.design_revision, field)
    return ModelMatching(loaded.plant, loaded.solved, run_sil(run))


def run_diagnosed_model(run: DiagnosisRun, field: str = "run_id") -> DiagnosedModel:
    """The best model of a succeeded run (raises as :func:`succeeded_report`)."""
    report = succeeded_report(run, field)
    try:
        return diagnosed_model(report)
    except ValueError as exc:
        raise Invalid(f"diagnosis run {run.id}: {exc}", field) from None


def model_document(run: DiagnosisRun) -> dict[str, Any]:
    """The diagnosed model of a succeeded run, as ``schemas.DiagnosedModelOut`` states it."""
    report = succeeded_report(run)
    dm = run_diagnosed_model(run)
    best = report["ranking"][0] if dm.effects else {}  # no mismatch (or within the plant's uncertainty): the nominal model
    effects = []
    for e, ci in zip(dm.effects, dm.intervals, strict=True):
        entry: dict[str, Any] = {"effect": e.name, "parameters": {k: float(v) for k, v in e.parameters.items()},
                                 "ci95": {k: [float(lo), float(hi)] for k, (lo, hi) in ci.items()}}
        if e.name == "motor_torque_gain":
            entry["scope"] = dm.motor_scope
        effects.append(entry)
    rev = run.design_revision
    sil = run_sil(run)
    return {"run_id": run.id, "verdict": str(report.get("verdict", "")), "label": str(best.get("label", "") or dm.source),
            "explanation": str(best.get("explanation", "")), "effects": effects, "motor_scope": dm.motor_scope,
            "design_revision": {"design_id": rev.design_id, "version": rev.version},
            "plant_revision": {"bicycle_id": rev.plant_revision.bicycle_id, "version": rev.plant_revision.version},
            "sil": {"v_avg": sil.v_avg, "k_low": sil.k_low, "k_high": sil.k_high},
            "trial_ids": [int(t) for t in run.trial_ids], "fit": report.get("fit"),
            "delta_bic": best.get("delta_bic")}


def compensated_gate(db: Session, table: StoredGainTable) -> SafetyReport:
    """The push gate of a compensated table: the nominal plant with the law's compensation, the
    diagnosed model of the run it came from, and that model at each edge of its 95 % intervals.

    Raises
    ------
    Invalid
        When the table's run is missing or has no diagnosed model (the gate cannot judge it).
    """
    record = compensation_record(table.compensation, "gain_table_id")
    if table.diagnosis_run_id is None:
        raise Invalid("a compensated table needs the diagnosis run it was designed from", "gain_table_id")
    run = load_run(db, table.diagnosis_run_id, "gain_table_id")
    dm = run_diagnosed_model(run, "gain_table_id")
    design = run_design(run, "gain_table_id")
    schedule = GainSchedule(np.asarray(table.speeds, dtype=float), np.asarray(table.F_total, dtype=float),
                            np.asarray(table.G, dtype=float))
    return check_compensated(design, dm, CompensationDesign(schedule, record.block.numerics()), rate_hz=LOOP_RATE_HZ)
