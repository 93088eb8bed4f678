"""Request and response bodies of the API (pydantic models, so the OpenAPI document describes them)."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from fastapi import Path
from pydantic import BaseModel, Field

from device_bridge.table import MAX_ROWS as DEVICE_MAX_ROWS
from refbike.service.fields import MAX_ID, Id, SilIn, SolveAtIn, Strict
from refbike.service.gain_table_store import CompensationRecord
from refbike.service.job_params import AnalysisOptions, MatchSensitivityParams, SensitivityParams
from refbike.store.models import ROLES

Role = Literal["admin", "designer", "reviewer", "viewer"]
assert set(Role.__args__) == set(ROLES)  # type: ignore[attr-defined]


#: an id in a path (``Id`` in a body)
IdPath = Annotated[int, Path(ge=1, le=MAX_ID)]


# --- accounts -----------------------------------------------------------------------------------
class LoginIn(Strict):
    username: str = Field(min_length=1, max_length=64)
    password: str = Field(min_length=1, max_length=1024)


class UserOut(BaseModel):
    id: int
    username: str
    role: Role
    active: bool
    created_at: datetime


class LoginOut(BaseModel):
    user: UserOut
    csrf_token: str = Field(description="send it in X-CSRF-Token on unsafe requests made with the session cookie")


class UserIn(Strict):
    username: str = Field(min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_.@-]+$")
    password: str = Field(min_length=10, max_length=1024)
    role: Role


class UserPatch(Strict):
    role: Role | None = None
    active: bool | None = None
    password: str | None = Field(default=None, min_length=10, max_length=1024)


class PasswordChange(Strict):
    current_password: str = Field(min_length=1, max_length=1024)
    new_password: str = Field(min_length=10, max_length=1024)


class TokenIn(Strict):
    name: str = Field(default="", max_length=128)
    days: float | None = Field(default=None, gt=0, le=3650, description="lifetime; none = until revoked")


class TokenOut(BaseModel):
    id: int
    name: str
    created_at: datetime
    expires_at: datetime | None
    revoked_at: datetime | None
    token: str | None = Field(default=None, description="shown once, at creation")


# --- bicycles -----------------------------------------------------------------------------------
class ParameterSetDoc(BaseModel):
    """A parameter set in the contract's JSON format (shared/spec/contracts.md section 1)."""

    name: str = Field(default="", max_length=200)
    parameters: dict[str, Any]
    uncertainty: dict[str, Any] | None = None
    notes: str = Field(default="", max_length=20000)


class BicycleIn(Strict):
    document: ParameterSetDoc | None = None
    benchmark_txt: str | None = Field(default=None, max_length=100000, description="BicycleParameters' <Name>Benchmark.txt text")
    name: str | None = Field(default=None, max_length=200, description="name for a benchmark_txt import")
    message: str = Field(default="", max_length=2000)


class RevisionSave(Strict):
    base_version: int = Field(ge=1, le=MAX_ID, description="the version this edit started from")
    document: ParameterSetDoc
    message: str = Field(default="", max_length=2000)


class Restore(Strict):
    version: int = Field(ge=1, le=MAX_ID, description="the version to bring back (as a new revision)")
    base_version: int = Field(ge=1, le=MAX_ID)
    message: str = Field(default="", max_length=2000)


class FieldWarningOut(BaseModel):
    field: str = Field(description="the field, as in problem documents (parameters.mB)")
    message: str


_WARNINGS = Field(default_factory=list, description="merely unusual values (saved anyway), each beside its field")


class BicycleRevisionOut(BaseModel):
    bicycle_id: int
    version: int
    document: dict[str, Any]
    message: str
    restored_from: int | None
    created_at: datetime
    created_by: int | None
    warnings: list[FieldWarningOut] = _WARNINGS


class BicycleOut(BaseModel):
    id: int
    name: str
    head_version: int
    created_at: datetime
    current: BicycleRevisionOut | None = None
    warnings: list[FieldWarningOut] = _WARNINGS


# --- designs ------------------------------------------------------------------------------------
class DesignIn(Strict):
    name: str = Field(min_length=1, max_length=200)
    bicycle_id: Id
    plant_version: int | None = Field(default=None, ge=1, le=MAX_ID, description="default: the bicycle's current version")
    changes: dict[str, float]
    dependent: list[str] = Field(max_length=26)
    solve_at: SolveAtIn
    message: str = Field(default="", max_length=2000)


class DesignSave(Strict):
    base_version: int = Field(ge=1, le=MAX_ID)
    name: str | None = Field(default=None, min_length=1, max_length=200)
    plant_version: int | None = Field(default=None, ge=1, le=MAX_ID)
    changes: dict[str, float]
    dependent: list[str] = Field(max_length=26)
    solve_at: SolveAtIn
    message: str = Field(default="", max_length=2000)


class DesignRevisionOut(BaseModel):
    design_id: int
    version: int
    plant_revision: dict[str, int] = Field(description="bicycle_id and version of the plant")
    changes: dict[str, Any]
    dependent: list[Any]
    solve_at: Any
    status: Literal["solved", "infeasible", "unsolved"]
    reference: Any = None
    dependent_values: Any = None
    residual: float | None
    feasible: bool | None
    violations: list[Any]
    message: str
    restored_from: int | None
    created_at: datetime
    created_by: int | None


class DesignOut(BaseModel):
    id: int
    name: str
    bicycle_id: int
    head_version: int
    created_at: datetime
    current: DesignRevisionOut | None = None


class EigenOut(BaseModel):
    speeds: list[float]
    eigenvalues: list[list[list[float]]] = Field(description="per speed four [re, im] pairs (1/s)")
    modes: dict[str, list[list[float] | None]]
    weave_speed: float | None
    capsize_speed: float | None


# --- gain tables, devices, pushes ---------------------------------------------------------------
class GainTableIn(Strict):
    name: str = Field(min_length=1, max_length=200)
    speeds: list[float] = Field(min_length=1, max_length=DEVICE_MAX_ROWS,
                                description=f"strictly increasing, m/s; at most {DEVICE_MAX_ROWS} (the device's row limit)")
    F_total: list[list[float]] = Field(max_length=DEVICE_MAX_ROWS, description="per speed [f1, f2, f3, f4]")
    G: list[list[float]] = Field(max_length=DEVICE_MAX_ROWS, description="per speed [g1, g2]")
    design_id: Id | None = None
    design_version: int | None = Field(default=None, ge=1, le=MAX_ID)
    notes: str = Field(default="", max_length=20000)


class GainTableOut(BaseModel):
    id: int
    name: str
    content_hash: str
    design_revision: dict[str, int] | None
    speeds: list[float]
    F_total: list[list[float]]
    G: list[list[float]]
    notes: str
    created_at: datetime
    created_by: int | None
    compensation: CompensationRecord | None = Field(
        default=None, description="a compensated table's block (contract section 5, what the firmware runs) and what its "
                                  "design predicted; the content hash covers the block")
    diagnosis_run_id: int | None = Field(default=None, description="the diagnosis run a compensated table was designed from")


class DeviceIn(Strict):
    name: str = Field(min_length=1, max_length=200)
    serial_url: str = Field(min_length=1, max_length=500, description="pyserial URL: /dev/ttyACM0, socket://host:port, loop://")
    notes: str = Field(default="", max_length=20000)


class DevicePatch(Strict):
    version: int = Field(ge=1, le=MAX_ID, description="the version this edit started from")
    name: str | None = Field(default=None, min_length=1, max_length=200)
    serial_url: str | None = Field(default=None, min_length=1, max_length=500)
    notes: str | None = Field(default=None, max_length=20000)
    retired: bool | None = None


class DeviceOut(BaseModel):
    id: int
    name: str
    serial_url: str
    notes: str
    version: int
    retired: bool
    created_at: datetime


class DeviceReachabilityOut(BaseModel):
    reachable: bool = Field(description="the device answered just now")
    detail: str = Field(description="what answered, or why nothing did")
    firmware: str | None = Field(default=None, description="firmware version text from HELLO (protocol devices)")
    checked_at: datetime


class PushIn(Strict):
    gain_table_id: Id
    confirm_device: str | None = Field(default=None, max_length=200,
                                       description="the device's name, typed by the person pushing (required to push)")
    confirm_table_hash: str | None = Field(default=None, min_length=8, max_length=64,
                                           description="the table's content hash or its first 8+ characters (required)")


class GainTableFromDesignIn(Strict):
    name: str = Field(min_length=1, max_length=200)
    design_id: Id
    design_version: int | None = Field(default=None, ge=1, le=MAX_ID)
    v_min: float = Field(default=1.0, gt=0, le=30, description="m/s")
    v_max: float = Field(default=8.0, gt=0, le=30, description="m/s")
    tolerance: float = Field(default=0.01, gt=0, le=0.5, description="allowed relative error of the closed-loop weave")
    notes: str = Field(default="", max_length=20000)


class PushOut(BaseModel):
    id: int
    device_id: int
    gain_table_id: int
    user_id: int | None
    created_at: datetime
    finished_at: datetime | None
    outcome: Literal["pending", "succeeded", "failed", "unconfirmed", "not_sent"]
    detail: str
    job_id: int | None = None
    table_hash: str | None = Field(default=None, description="the pushed table's content_hash (the one every page shows)")
    safety: dict[str, Any] | None = Field(default=None, description="the safety gate's report: passed, and each check's "
                                          "name, passed, message, value and limit")


# --- trials, analyses, diagnosis, jobs ----------------------------------------------------------
class TrialOut(BaseModel):
    id: int
    filename: str
    sha256: str
    size: int
    kind: str | None
    controller: str | None
    speed_mps: float | None
    frequency_hz: float | None
    meta: dict[str, Any]
    review_status: str
    created_at: datetime
    created_by: int | None
    notes: str = ""
    archived: bool = False
    archived_at: datetime | None = None


class TrialPatch(Strict):
    """Corrected metadata of a trial: only the fields given change; null clears kind, controller, speed or frequency."""

    kind: Literal["impulse", "sine"] | None = None
    controller: Literal["sil", "mm"] | None = None
    speed_mps: float | None = Field(default=None, gt=0, le=50, description="m/s")
    frequency_hz: float | None = Field(default=None, gt=0, le=100, description="Hz, sine trials")
    notes: str | None = Field(default=None, max_length=20000)


class ArchiveIn(Strict):
    reason: str = Field(default="", max_length=2000)


class TrialEventOut(BaseModel):
    id: int
    at: datetime
    user_id: int | None
    action: str
    detail: dict[str, Any]


class ReviewIn(Strict):
    status: Literal["accepted", "rejected", "needs_work"]
    comment: str = Field(default="", max_length=20000)


class ReviewOut(BaseModel):
    id: int
    trial_id: int
    status: str
    comment: str
    created_at: datetime
    created_by: int | None


class JobOut(BaseModel):
    id: int
    kind: str
    params: dict[str, Any]
    status: Literal["queued", "running", "succeeded", "failed", "cancelled"]
    progress: float
    message: str
    cancel_requested: bool
    result: Any = None
    error: Any = None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    created_by: int | None


class AnalysisIn(Strict):
    params: AnalysisOptions = Field(default_factory=AnalysisOptions, description="how to analyse; the trial is the path's")


class AnalysisOut(BaseModel):
    id: int
    trial_id: int
    params: dict[str, Any]
    created_at: datetime
    job: JobOut | None


class DiagnosisIn(Strict):
    trial_ids: list[Id] = Field(min_length=1, max_length=1000)
    design_id: Id = Field(description="the design (plant revision and matching) the trials were run with")
    design_version: int | None = Field(default=None, ge=1, le=MAX_ID)
    sil: SilIn | None = Field(default=None, description="the steer-into-lean controller; default the thesis's (THESIS_SIL)")


class DiagnosisOut(BaseModel):
    id: int
    trial_ids: list[int]
    design_revision: dict[str, int] | None
    created_at: datetime
    job: JobOut | None


class EffectOut(BaseModel):
    effect: str = Field(description="name in the effect vocabulary (contract section 4)")
    parameters: dict[str, float] = Field(description="the fitted values, in the contract's units")
    ci95: dict[str, list[float]] = Field(description="per parameter [low, high], the 95 % interval")
    scope: str | None = Field(default=None, description="motor_torque_gain only: what the factor scales")


class DiagnosedModelOut(BaseModel):
    """The best model of a succeeded diagnosis run: what later steps (validate, compensate, the push gate) use."""

    run_id: int
    verdict: str
    label: str
    explanation: str
    effects: list[EffectOut]
    motor_scope: str
    design_revision: dict[str, int] = Field(description="the design it was fitted against (design_id, version)")
    plant_revision: dict[str, int] = Field(description="that design's plant (bicycle_id, version)")
    sil: dict[str, float]
    trial_ids: list[int] = Field(description="the trials it was fitted to")
    fit: dict[str, Any] | None = Field(default=None, description="the report's fit block (nominal, best)")
    delta_bic: float | None = None


class ValidateIn(Strict):
    trial_ids: list[Id] = Field(min_length=1, max_length=1000, description="stored trials to predict with the run's model")


class CompensateIn(Strict):
    name: str = Field(min_length=1, max_length=200, description="the new gain table's name")
    notes: str = Field(default="", max_length=20000)


class TrialGainTableIn(Strict):
    gain_table_id: Id | None = Field(description="the table that was on the bike for this trial; null: none (SIL only)")
    comment: str = Field(default="", max_length=2000)


class TrialGainTableOut(BaseModel):
    trial_id: int
    gain_table_id: int | None
    content_hash: str | None
    compensated: bool
    source: Literal["recorded", "tagged", "none"] = Field(
        description="recorded: the bridge's provenance of a recorded trial; tagged: a person said so; none: unknown")
    comment: str = ""
    created_at: datetime | None = None


class SensitivityJob(Strict):
    """Sensitivity of the open-loop weave eigenvalue to every parameter (quick, in the worker)."""

    kind: Literal["sensitivity"]
    params: SensitivityParams


class MatchSensitivityJob(Strict):
    """One-at-a-time and Sobol studies of a model-matching design (refbike.sensitivity, on Dask)."""

    kind: Literal["match_sensitivity"]
    params: MatchSensitivityParams


JobIn = Annotated[SensitivityJob | MatchSensitivityJob, Field(discriminator="kind")]
