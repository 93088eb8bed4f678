"""The registry: every kind of job and the code that runs it, stated once, here."""

from __future__ import annotations

from refbike.service.jobs import analysis, compensate, diagnosis, match_sensitivity, push, record, sensitivity, validate
from refbike.service.jobs.context import JobFunction

__all__ = ["JOB_KINDS"]

JOB_KINDS: dict[str, JobFunction] = {
    "sensitivity": sensitivity.run,
    "match_sensitivity": match_sensitivity.run,
    "push": push.run,
    "analysis": analysis.run,
    "diagnosis": diagnosis.run,
    "record": record.run,
    "validate": validate.run,
    "compensate": compensate.run,
}
