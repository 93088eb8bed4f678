"""What a job's code sees: its parameters, progress reports (where a cancel is seen) and its failures."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from refbike.service.settings import Settings
from refbike.store.models import Job

__all__ = ["JobContext", "JobCancelled", "JobFailed", "JobFunction"]


class JobCancelled(Exception):
    """Raised inside a job when its cancel was requested."""


class JobFailed(Exception):
    """A job's expected failure: ``field`` names the parameter at fault (if any)."""

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


@dataclass
class JobContext:
    """One running job: its validated ``params``, the database, the settings (the Dask cluster)."""

    job_id: int
    params: dict[str, Any]
    sessions: sessionmaker[Session]
    user_id: int | None = None
    worker: str | None = None
    settings: Settings | None = None

    def _gone(self, job: Job | None) -> bool:
        """Cancelled, or no longer this worker's (its lease expired and it was released)."""
        return (job is None or bool(job.cancel_requested) or job.status != "running"
                or (self.worker is not None and job.worker != self.worker))

    def cancelled(self) -> bool:
        """True once a cancel was requested (for computations that stop on their own)."""
        with self.sessions() as db:
            return self._gone(db.get(Job, self.job_id))

    def progress(self, fraction: float, message: str = "") -> None:
        """Record progress (0..1); raises :class:`JobCancelled` if a cancel was requested."""
        with self.sessions() as db:
            job = db.get(Job, self.job_id)
            if self._gone(job):
                raise JobCancelled()
            job.progress = float(min(max(fraction, 0.0), 1.0))
            if message:
                job.message = message
            db.commit()


#: the code of one kind of job: returns the JSON-ready result stored in the job row
JobFunction = Callable[[JobContext], Any]
