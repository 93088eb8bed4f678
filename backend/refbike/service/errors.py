"""Typed errors of the service layer: the routers map them to problem documents, the jobs to failures.

The service layer (trial store, design loading, stored windows, the job queue) never sees HTTP
types; it raises these, each naming the request field at fault. ``NotFound`` (404) is the store's
own :class:`refbike.store.repositories.NotFound`.
"""

from __future__ import annotations

from refbike.store.repositories import NotFound

__all__ = ["ServiceError", "Invalid", "Conflict", "NotFound"]


class ServiceError(Exception):
    """A refusal the caller can act on: ``title`` heads the problem, ``field`` names the field at fault."""

    status = 422
    default_title = "Invalid request"

    def __init__(self, message: str, field: str | None = None, title: str | None = None) -> None:
        super().__init__(message)
        self.field = field
        self.title = title or self.default_title


class Invalid(ServiceError):
    """The request is well formed but cannot be done as asked (answered 422)."""


class Conflict(ServiceError):
    """The request conflicts with what is stored (answered 409)."""

    status = 409
    default_title = "Conflict"
