"""Typed errors of the service layer: the routers map them to problem documents, the jobs to failures.

The service layer (trial store, design loading, stored windows, the job queue) never sees HTTP
types; it raises these, each naming the request field at fault. ``NotFound`` (404) is the store's
own :class:`refbike.store.repositories.NotFound`.
"""

from __future__ import annotations

from typing import Any

from refbike.store.repositories import NotFound

__all__ = ["ServiceError", "Invalid", "Conflict", "NotReady", "NotFound"]


class ServiceError(Exception):
    """A refusal the caller can act on: ``title`` heads the problem, ``field`` names the field at fault."""

    status = 422
    default_title = "Invalid request"

    def __init__(self, message: str, field: str | None = None, title: str | None = None, **extra: Any) -> None:
        super().__init__(message)
        self.field = field
        self.title = title or self.default_title
        #: further members of the problem document (JSON values), e.g. the refused push's id
        self.extra = extra


class Invalid(ServiceError):
    """The request is well formed but cannot be done as asked (answered 422)."""


class Conflict(ServiceError):
    """The request conflicts with what is stored (answered 409)."""

    status = 409
    default_title = "Conflict"


class NotReady(Conflict):
    """The resource exists but is not in a state the request needs (e.g. a run that has not succeeded; 409)."""

    default_title = "Not ready"
