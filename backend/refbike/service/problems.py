"""Errors as RFC 9457 problem documents (``application/problem+json``) naming the field at fault."""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from sqlalchemy.exc import IntegrityError, OperationalError
from starlette.exceptions import HTTPException as StarletteHTTPException

from refbike.dynamics.errors import DynamicsError, ParameterError
from refbike.service.errors import ServiceError

__all__ = ["Problem", "ProblemModel", "install_problem_handlers", "PROBLEM_RESPONSES", "problem_response"]

log = logging.getLogger("refbike.service")

MEDIA_TYPE = "application/problem+json"


class ProblemModel(BaseModel):
    """A problem document (RFC 9457). ``field`` names the request field at fault, when one is."""

    type: str = "about:blank"
    title: str
    status: int
    detail: str = ""
    field: str | None = None
    errors: list[dict[str, Any]] | None = Field(default=None, description="every field error, for validation problems")
    current: dict[str, Any] | None = Field(default=None, description="the current revision, for version conflicts")


class Problem(Exception):
    """Raise to answer with a problem document."""

    def __init__(self, status: int, title: str, detail: str = "", field: str | None = None,
                 headers: dict[str, str] | None = None, **extra: Any) -> None:
        super().__init__(detail or title)
        self.status, self.title, self.detail, self.field = status, title, detail, field
        self.headers = headers
        self.extra = extra


def problem_response(status: int, title: str, detail: str = "", field: str | None = None,
                     headers: dict[str, str] | None = None, **extra: Any) -> JSONResponse:
    body: dict[str, Any] = {"type": "about:blank", "title": title, "status": status, "detail": detail}
    if field is not None:
        body["field"] = field
    body.update({k: v for k, v in extra.items() if v is not None})
    return JSONResponse(body, status_code=status, media_type=MEDIA_TYPE, headers=headers)


_TITLES = {400: "Bad request", 401: "Not authenticated", 403: "Forbidden", 404: "Not found",
           405: "Method not allowed", 409: "Conflict", 413: "Payload too large", 415: "Unsupported media type",
           422: "Invalid request", 429: "Too many requests", 500: "Internal server error", 503: "Unavailable"}


def _loc_to_field(loc: tuple[Any, ...] | list[Any]) -> str:
    parts = [str(p) for p in loc]
    if parts and parts[0] in ("body", "query", "path", "header", "cookie", "form"):
        parts = parts[1:] or parts
    return ".".join(parts)


def _error_field(error: dict[str, Any]) -> str:
    loc = list(error.get("loc", ()))
    if error.get("type") in ("union_tag_invalid", "union_tag_not_found"):
        # the tag field itself is at fault (e.g. an unknown job "kind")
        loc.append(str((error.get("ctx") or {}).get("discriminator", "")).strip("'\""))
    return _loc_to_field(loc)


def install_problem_handlers(app: FastAPI) -> None:
    @app.exception_handler(Problem)
    async def _problem(_: Request, exc: Problem) -> JSONResponse:
        return problem_response(exc.status, exc.title, exc.detail, exc.field, exc.headers, **exc.extra)

    @app.exception_handler(RequestValidationError)
    async def _validation(_: Request, exc: RequestValidationError) -> JSONResponse:
        errors = [{"field": _error_field(e), "message": e.get("msg", ""), "type": e.get("type", "")} for e in exc.errors()]
        first = errors[0] if errors else {"field": None, "message": "invalid request"}
        return problem_response(422, "Invalid request", f"{first['field']}: {first['message']}", first["field"], errors=errors)

    @app.exception_handler(StarletteHTTPException)
    async def _http(_: Request, exc: StarletteHTTPException) -> JSONResponse:
        detail = exc.detail if isinstance(exc.detail, str) else ""
        return problem_response(exc.status_code, _TITLES.get(exc.status_code, "Error"), detail,
                                headers=getattr(exc, "headers", None))

    @app.exception_handler(ServiceError)
    async def _service(_: Request, exc: ServiceError) -> JSONResponse:
        return problem_response(exc.status, exc.title, str(exc), exc.field, **exc.extra)

    @app.exception_handler(ParameterError)
    async def _parameter(_: Request, exc: ParameterError) -> JSONResponse:
        return problem_response(422, "Invalid parameter set", str(exc), exc.field)

    @app.exception_handler(DynamicsError)
    async def _dynamics(_: Request, exc: DynamicsError) -> JSONResponse:
        field = getattr(exc, "field", None) or getattr(exc, "constraint", None)
        return problem_response(422, "Computation refused", str(exc), field)

    @app.exception_handler(IntegrityError)
    async def _integrity(_: Request, exc: IntegrityError) -> JSONResponse:
        log.info("integrity error: %s", exc.orig)
        return problem_response(409, "Conflict", "the change conflicts with stored data (a duplicate or a concurrent edit)")

    @app.exception_handler(OperationalError)
    async def _operational(_: Request, exc: OperationalError) -> JSONResponse:
        log.warning("database unavailable: %s", exc.orig)
        return problem_response(503, "Unavailable", "the database is busy or unreachable; retry", headers={"Retry-After": "1"})

    @app.exception_handler(Exception)
    async def _unexpected(_: Request, exc: Exception) -> JSONResponse:  # pragma: no cover - safety net
        log.exception("unhandled error")
        return problem_response(500, "Internal server error", "an unexpected error occurred; it has been logged")


def _doc(description: str) -> dict[str, Any]:
    return {"description": description, "content": {MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/ProblemModel"}}}}


#: responses every authenticated route may give, for the OpenAPI document
PROBLEM_RESPONSES: dict[int | str, dict[str, Any]] = {
    401: _doc("Not authenticated"),
    403: _doc("The role may not do this, or the CSRF token is missing"),
    422: _doc("Invalid request; `field` names the field at fault"),
}
