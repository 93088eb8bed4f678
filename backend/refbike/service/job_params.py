"""The parameters of every kind of job, each a strict schema: unknown keys refused, every number bounded.

A job's ``params`` are validated against its kind's schema when it is submitted (the stored row
holds only what the schema allows) and again when a worker runs it. The Dask cluster a study runs
on is not a parameter: it comes from the settings (``REFBIKE_DASK_SCHEDULER``, ``REFBIKE_DASK_WORKERS``).
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field, model_validator

from refbike.service.fields import MAX_ID, Frequency, Id, SilIn, SolveAtIn, Speed, Strict

__all__ = ["JOB_PARAMS", "MAX_DURATION_S", "SensitivityParams", "SensitivityOptions", "MatchSensitivityParams", "PushParams",
           "AnalysisOptions", "AnalysisParams", "DiagnosisParams", "ValidateParams", "CompensateParams", "PerturbationIn", "RecordingIn", "RecordParams"]

#: longest recording when no duration is given (the ``record`` job then runs until stopped), s
MAX_DURATION_S = 1800.0

Version = Field(default=None, ge=1, le=MAX_ID)
ParameterName = Field(min_length=1, max_length=16, pattern=r"^[A-Za-z][A-Za-z0-9_]*$")


class SensitivityParams(Strict):
    bicycle_id: Id
    version: int | None = Version
    speeds: list[Speed] = Field(default_factory=lambda: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0], min_length=1, max_length=200)
    relative_step: float = Field(default=1e-3, gt=0, le=0.1)


class ToleranceIn(Strict):
    eigenvalue_error: float = Field(default=0.2, gt=0, le=100, description="1/s")
    bode_error: float = Field(default=1.0, gt=0, le=100, description="dB")


class StudyDesignIn(Strict):
    """What the study is of, echoed in the result's ``setup`` for the pages."""

    id: Id | None = None
    version: int | None = Version
    name: str = Field(default="", max_length=200)


class SensitivityOptions(Strict):
    """Overrides of ``refbike.sensitivity.job.DEFAULT_OPTIONS`` (unset: the default)."""

    changed: dict[str, float] | None = Field(default=None, max_length=26)
    dependent: list[str] | None = Field(default=None, min_length=1, max_length=26)
    solve_at: SolveAtIn | None = None
    sil: SilIn | None = None
    speeds: list[Speed] | None = Field(default=None, min_length=1, max_length=200)
    bode_speed: float | None = Field(default=None, gt=0, le=30, description="m/s")
    frequencies_hz: list[Frequency] | None = Field(default=None, min_length=1, max_length=500)
    names: list[str] | None = Field(default=None, min_length=1, max_length=26)
    studies: list[Literal["oat", "sobol"]] | None = Field(default=None, min_length=1, max_length=2)
    oat_points: int | None = Field(default=None, ge=2, le=201)
    sobol_n: int | None = Field(default=None, ge=8, le=8192)
    num_resamples: int | None = Field(default=None, ge=10, le=2000)
    conf_level: float | None = Field(default=None, gt=0, lt=1)
    seed: int | None = Field(default=None, ge=0, le=2**32 - 1)
    tolerance: ToleranceIn | None = None
    batch_size: int | None = Field(default=None, ge=1, le=100_000)
    design: StudyDesignIn | None = None


class MatchSensitivityParams(Strict):
    bicycle_id: Id
    version: int | None = Version
    options: SensitivityOptions | None = Field(default=None, description="overrides of refbike.sensitivity.job.DEFAULT_OPTIONS")


class SafetyCheckIn(Strict):
    """One check of the safety gate, as the gate reported it."""

    #: a compensated table's checks name the model they judge under (``stability under the diagnosed
    #: model with motor_torque_gain.k at the low end of its 95 % interval (0.8)``)
    name: str = Field(max_length=400)
    passed: bool
    message: str = Field(max_length=2000)
    value: float | None = None
    limit: float | None = None


class SafetyReportIn(Strict):
    passed: bool
    checks: list[SafetyCheckIn] = Field(max_length=128)


class PushParams(Strict):
    push_id: Id
    #: the gate's report at submission (every push shows it) and the pushed table's content_hash
    safety: SafetyReportIn | None = None
    table_hash: str | None = Field(default=None, pattern=r"^[0-9a-f]{64}$")


class AnalysisOptions(Strict):
    """How a trial is analysed (the trial is the one in the path)."""

    method: Literal["default", "thesis"] = "default"


class AnalysisParams(AnalysisOptions):
    trial_id: Id


class DiagnosisParams(Strict):
    trial_ids: list[Id] = Field(min_length=1, max_length=1000)
    design_revision_id: Id
    sil: SilIn | None = None


class ValidateParams(Strict):
    """Check a diagnosis run's model against stored trials (``refbike.diagnosis.validate``)."""

    run_id: Id
    trial_ids: list[Id] = Field(min_length=1, max_length=1000)


class CompensateParams(Strict):
    """Design and store the compensated gain table of a diagnosis run."""

    run_id: Id
    name: str = Field(min_length=1, max_length=200)
    notes: str = Field(default="", max_length=20000)


class PerturbationIn(Strict):
    """What the simulated bike is pushed with while recording (real firmware refuses PERTURB)."""

    kind: Literal["impulse", "sine", "none"] = Field(description="impulse: lean-torque pushes; sine: hand-torque sine")
    amplitude: float | None = Field(default=None, gt=0, le=50, description="N m (default 40 for a 0.1 s impulse, 1 for a sine)")
    duration_s: float | None = Field(default=None, gt=0, le=MAX_DURATION_S,
                                     description="one impulse's length (default 0.1 s) or the sine's")
    every_s: float | None = Field(default=None, ge=1, le=600, description="impulse period, s (default 8)")
    first_s: float | None = Field(default=None, ge=0, le=600, description="first perturbation after this many seconds (default 3.5)")
    frequency_hz: float | None = Field(default=None, gt=0, le=100, description="sine frequency (default: the trial's)")


class RecordingIn(Strict):
    kind: Literal["impulse", "sine"]
    controller: Literal["sil", "mm"] = Field(description="sil: gain table off; mm: model matching on (the device is switched)")
    speed_mps: float = Field(gt=0, le=50)
    frequency_hz: float | None = Field(default=None, gt=0, le=100, description="sine trials: the input frequency")
    duration_s: float | None = Field(default=None, gt=0, le=MAX_DURATION_S, description="stop after this long; none: until stopped")
    perturbation: PerturbationIn | None = None
    legacy_csv: bool | None = Field(default=None, description="record the plain CSV stream; default: the device's notes say `legacy-csv`")

    @model_validator(mode="after")
    def _sine_needs_frequency(self) -> RecordingIn:
        if self.kind == "sine" and self.frequency_hz is None:
            raise ValueError("frequency_hz: a sine trial needs its frequency")
        if self.kind == "impulse" and self.frequency_hz is not None:
            raise ValueError("frequency_hz: only sine trials have a frequency")
        return self


class RecordParams(RecordingIn):
    device_id: Id


#: every kind of job and the schema of its parameters
JOB_PARAMS: dict[str, type[BaseModel]] = {
    "sensitivity": SensitivityParams,
    "match_sensitivity": MatchSensitivityParams,
    "push": PushParams,
    "analysis": AnalysisParams,
    "diagnosis": DiagnosisParams,
    "record": RecordParams,
    "validate": ValidateParams,
    "compensate": CompensateParams,
}
