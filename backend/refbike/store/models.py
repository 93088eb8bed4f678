"""SQLAlchemy 2 models of everything RefBike stores.

Nothing is ever lost: parameter sets and reference designs are immutable revisions (an edit adds a
revision, ``head_version`` on the parent names the current one), gain tables and trial bytes are
immutable and content-hashed, reviews and pushes are append-only, and edits of mutable rows
(devices, users) leave an audit event with the old values.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
    text,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

__all__ = [
    "Base", "utcnow", "User", "AuthSession", "ApiToken", "LoginFailure", "AuditEvent",
    "Bicycle", "BicycleRevision", "Design", "DesignRevision", "StoredGainTable", "Device", "Push",
    "StoredTrial", "TrialGainTable", "TrialReview", "Analysis", "DiagnosisRun", "Job", "ROLES", "TrialWindows",
]

#: roles, most to least privileged
ROLES: tuple[str, ...] = ("admin", "designer", "reviewer", "viewer")

NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utcnow() -> datetime:
    return datetime.now(UTC)


class UTCDateTime(TypeDecorator[datetime]):
    """Timezone-aware UTC timestamps on every backend (SQLite drops the offset otherwise)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Any) -> datetime | None:
        if value is not None and value.tzinfo is None:
            value = value.replace(tzinfo=UTC)
        return value.astimezone(UTC) if value is not None else None

    def process_result_value(self, value: datetime | None, dialect: Any) -> datetime | None:
        if value is not None and value.tzinfo is None:
            value = value.replace(tzinfo=UTC)
        return value


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)
    type_annotation_map = {datetime: UTCDateTime(), dict[str, Any]: JSON(), list[Any]: JSON()}


class User(Base):
    __tablename__ = "users"
    # one account name whatever its case: "Admin" cannot sit beside "admin"
    __table_args__ = (Index("uq_users_username_lower", text("lower(username)"), unique=True),)
    id: Mapped[int] = mapped_column(primary_key=True)
    username: Mapped[str] = mapped_column(String(64), unique=True)
    password_hash: Mapped[str] = mapped_column(String(255))
    role: Mapped[str] = mapped_column(String(16))
    active: Mapped[bool] = mapped_column(Boolean, default=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class AuthSession(Base):
    """A browser session: the cookie holds a random token, the table its sha256."""

    __tablename__ = "auth_sessions"
    id: Mapped[int] = mapped_column(primary_key=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    csrf_token: Mapped[str] = mapped_column(String(64))
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id"), index=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    expires_at: Mapped[datetime]
    revoked_at: Mapped[datetime | None]
    user: Mapped[User] = relationship(lazy="joined")


class ApiToken(Base):
    """A bearer token for scripts (no cookie, so no CSRF check)."""

    __tablename__ = "api_tokens"
    id: Mapped[int] = mapped_column(primary_key=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    name: Mapped[str] = mapped_column(String(128), default="")
    user_id: Mapped[int] = mapped_column(ForeignKey("users.id"), index=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    expires_at: Mapped[datetime | None]
    revoked_at: Mapped[datetime | None]
    user: Mapped[User] = relationship(lazy="joined")


class LoginFailure(Base):
    __tablename__ = "login_failures"
    id: Mapped[int] = mapped_column(primary_key=True)
    username: Mapped[str] = mapped_column(String(64), index=True)
    client: Mapped[str] = mapped_column(String(64), index=True)
    at: Mapped[datetime] = mapped_column(default=utcnow, index=True)


class AuditEvent(Base):
    """Who changed what, with the values that were replaced."""

    __tablename__ = "audit_events"
    id: Mapped[int] = mapped_column(primary_key=True)
    at: Mapped[datetime] = mapped_column(default=utcnow)
    user_id: Mapped[int | None] = mapped_column(ForeignKey("users.id"))
    action: Mapped[str] = mapped_column(String(64))
    entity: Mapped[str] = mapped_column(String(32))
    entity_id: Mapped[int | None]
    detail: Mapped[dict[str, Any]] = mapped_column(default=dict)


class Bicycle(Base):
    __tablename__ = "bicycles"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    head_version: Mapped[int] = mapped_column(Integer, default=1)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"))


class BicycleRevision(Base):
    """One immutable parameter set of a bicycle (the contract's JSON document)."""

    __tablename__ = "bicycle_revisions"
    __table_args__ = (UniqueConstraint("bicycle_id", "version"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    bicycle_id: Mapped[int] = mapped_column(ForeignKey("bicycles.id"), index=True)
    version: Mapped[int]
    document: Mapped[dict[str, Any]]
    message: Mapped[str] = mapped_column(Text, default="")
    restored_from: Mapped[int | None]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"))


class Design(Base):
    __tablename__ = "designs"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    bicycle_id: Mapped[int] = mapped_column(ForeignKey("bicycles.id"), index=True)
    head_version: Mapped[int] = mapped_column(Integer, default=1)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"))


class DesignRevision(Base):
    """One immutable reference design, tied to the plant revision it was solved against."""

    __tablename__ = "design_revisions"
    __table_args__ = (UniqueConstraint("design_id", "version"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    design_id: Mapped[int] = mapped_column(ForeignKey("designs.id"), index=True)
    version: Mapped[int]
    plant_revision_id: Mapped[int] = mapped_column(ForeignKey("bicycle_revisions.id"))
    changes: Mapped[dict[str, Any]]
    dependent: Mapped[list[Any]]
    solve_at: Mapped[Any] = mapped_column(JSON)
    #: solver outcome: "solved", "infeasible" or "unsolved" (solver not available)
    status: Mapped[str] = mapped_column(String(16))
    reference: Mapped[Any] = mapped_column(JSON, nullable=True)
    dependent_values: Mapped[Any] = mapped_column(JSON, nullable=True)
    residual: Mapped[float | None] = mapped_column(Float)
    feasible: Mapped[bool | None]
    violations: Mapped[list[Any]] = mapped_column(default=list)
    message: Mapped[str] = mapped_column(Text, default="")
    restored_from: Mapped[int | None]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"))
    plant_revision: Mapped[BicycleRevision] = relationship(lazy="joined")


class StoredGainTable(Base):
    """An immutable gain table: a speed grid with F_total (n, 4) and G (n, 2)."""

    __tablename__ = "gain_tables"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    content_hash: Mapped[str] = mapped_column(String(64), unique=True)
    design_revision_id: Mapped[int | None] = mapped_column(ForeignKey("design_revisions.id"))
    speeds: Mapped[list[Any]]
    F_total: Mapped[list[Any]]
    G: Mapped[list[Any]]
    notes: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"))
    #: a compensated table's record (``gain_table_store.CompensationRecord``: the contract's block and
    #: what its design predicted); None for a plain table. The content hash covers the block.
    compensation: Mapped[Any] = mapped_column(JSON, nullable=True)
    #: the diagnosis run a compensated table was designed from
    diagnosis_run_id: Mapped[int | None] = mapped_column(ForeignKey("diagnosis_runs.id"), index=True)
    design_revision: Mapped[DesignRevision | None] = relationship(lazy="joined")


class Device(Base):
    __tablename__ = "devices"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    serial_url: Mapped[str] = mapped_column(String(500))
    notes: Mapped[str] = mapped_column(Text, default="")
    version: Mapped[int] = mapped_column(Integer, default=1, server_default="1")
    retired: Mapped[bool] = mapped_column(Boolean, default=False)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"))


class Push(Base):
    """A gain-table push to a device: who, when, which table, outcome."""

    __tablename__ = "pushes"
    id: Mapped[int] = mapped_column(primary_key=True)
    device_id: Mapped[int] = mapped_column(ForeignKey("devices.id"), index=True)
    gain_table_id: Mapped[int] = mapped_column(ForeignKey("gain_tables.id"))
    user_id: Mapped[int | None] = mapped_column(ForeignKey("users.id"))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    finished_at: Mapped[datetime | None]
    #: "pending", "succeeded", "failed", "unconfirmed" (link lost after ACTIVATE) or "not_sent"
    outcome: Mapped[str] = mapped_column(String(16))
    detail: Mapped[str] = mapped_column(Text, default="")


class StoredTrial(Base):
    """An uploaded recording, its bytes kept verbatim with their sha256."""

    __tablename__ = "trials"
    id: Mapped[int] = mapped_column(primary_key=True)
    filename: Mapped[str] = mapped_column(String(500))
    content: Mapped[bytes] = mapped_column(LargeBinary, deferred=True)
    sha256: Mapped[str] = mapped_column(String(64), unique=True)
    size: Mapped[int]
    kind: Mapped[str | None] = mapped_column(String(16))
    controller: Mapped[str | None] = mapped_column(String(16))
    speed_mps: Mapped[float | None]
    frequency_hz: Mapped[float | None]
    meta: Mapped[dict[str, Any]] = mapped_column(default=dict)
    review_status: Mapped[str] = mapped_column(String(16), default="pending")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"))
    notes: Mapped[str] = mapped_column(Text, default="", server_default="")
    #: set when archived: hidden from pickers and the review plots, never deleted, restorable
    archived_at: Mapped[datetime | None]


class TrialGainTable(Base):
    """Which gain table was on the bike for a trial, as a person tagged it: immutable rows, the newest wins.

    ``gain_table_id`` None says "no table" (SIL only, or unknown); a recorded trial's own
    provenance (``meta.recording.gain_table_hash``) is what the bridge saw and is never changed.
    """

    __tablename__ = "trial_gain_tables"
    id: Mapped[int] = mapped_column(primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id"), index=True)
    gain_table_id: Mapped[int | None] = mapped_column(ForeignKey("gain_tables.id"))
    comment: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"))


class TrialReview(Base):
    __tablename__ = "trial_reviews"
    id: Mapped[int] = mapped_column(primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id"), index=True)
    status: Mapped[str] = mapped_column(String(16))
    comment: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"))


class Job(Base):
    """A background computation with status, progress and cancel."""

    __tablename__ = "jobs"
    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[str] = mapped_column(String(32))
    params: Mapped[dict[str, Any]] = mapped_column(default=dict)
    #: "queued", "running", "succeeded", "failed" or "cancelled"
    status: Mapped[str] = mapped_column(String(16), default="queued", index=True)
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    message: Mapped[str] = mapped_column(Text, default="")
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    result: Mapped[Any] = mapped_column(JSON, nullable=True)
    error: Mapped[Any] = mapped_column(JSON, nullable=True)
    worker: Mapped[str | None] = mapped_column(String(128))
    #: the worker holds the job until then and renews it while it runs; past it the job is failed or requeued
    lease_expires_at: Mapped[datetime | None]
    heartbeat_at: Mapped[datetime | None]
    #: times a worker claimed the job
    attempts: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    #: a recording is asked to end and store its trial (``POST /api/recordings/{id}/stop``)
    stop_requested: Mapped[bool] = mapped_column(Boolean, default=False, server_default="0")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None]
    finished_at: Mapped[datetime | None]
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"))


class Analysis(Base):
    __tablename__ = "analyses"
    id: Mapped[int] = mapped_column(primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id"), index=True)
    job_id: Mapped[int | None] = mapped_column(ForeignKey("jobs.id"))
    params: Mapped[dict[str, Any]] = mapped_column(default=dict)
    job: Mapped[Job | None] = relationship(lazy="joined")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"))


class DiagnosisRun(Base):
    __tablename__ = "diagnosis_runs"
    id: Mapped[int] = mapped_column(primary_key=True)
    design_revision_id: Mapped[int | None] = mapped_column(ForeignKey("design_revisions.id"))
    trial_ids: Mapped[list[Any]]
    job_id: Mapped[int | None] = mapped_column(ForeignKey("jobs.id"))
    job: Mapped[Job | None] = relationship(lazy="joined")
    design_revision: Mapped[DesignRevision | None] = relationship(lazy="joined")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"))


class TrialWindows(Base):
    """A person's adjusted analysis windows of a trial: immutable rows, the newest one wins.

    ``windows`` is ``[[start, stop], ...]`` (rows) or ``None`` (back to the detected windows);
    ``originals`` the detected windows at the time, as ``Window.as_dict()``.
    """

    __tablename__ = "trial_windows"
    id: Mapped[int] = mapped_column(primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id"), index=True)
    windows: Mapped[Any] = mapped_column(JSON, nullable=True)
    originals: Mapped[list[Any]] = mapped_column(default=list)
    comment: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("users.id"))
