"""Request bodies bounded before anything reads them (an ASGI middleware).

A body is refused with 413 when its ``Content-Length`` is over the route's limit, before the
application, authentication or the multipart parser sees a byte; a body sent without a length
(chunked) is counted as it streams and refused the moment it passes the limit, so neither memory
nor the upload spool grows past it. Upload routes (multipart) get ``max_upload_bytes``, every
other request ``max_json_bytes``. Upload routes also check the credentials before the body is
read: FastAPI parses (and spools) a form before it runs the route's dependencies, so an anonymous
upload would otherwise be stored on disk before its 401.
"""

from __future__ import annotations

from collections.abc import Iterable

from starlette.datastructures import Headers
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from refbike.service.problems import Problem, problem_response
from refbike.service.settings import Settings

__all__ = ["BodyLimits", "BodyTooLarge", "UPLOAD_ROUTES", "MULTIPART_OVERHEAD"]

#: (method, path) of the routes that take a multipart upload, and the permission they need
UPLOAD_ROUTES: dict[tuple[str, str], str] = {("POST", "/api/trials"): "trials"}
#: room for the multipart framing and form fields around an upload of ``max_upload_bytes``
MULTIPART_OVERHEAD = 64 * 1024


class BodyTooLarge(HTTPException):
    """Raised from ``receive`` when a streamed body passes its limit (answered as a 413 problem)."""

    def __init__(self, limit: int) -> None:
        super().__init__(413, f"the body is larger than this route's limit of {limit} bytes", {"Connection": "close"})


class BodyLimits:
    """The middleware; ``upload_routes`` maps (method, path) to the permission an upload needs."""

    def __init__(self, app: ASGIApp, settings: Settings, upload_routes: dict[tuple[str, str], str] | None = None) -> None:
        self.app = app
        self.settings = settings
        self.upload_routes = dict(UPLOAD_ROUTES if upload_routes is None else upload_routes)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        route = (scope["method"], scope["path"].rstrip("/") or "/")
        permission = self.upload_routes.get(route)
        limit = self.settings.max_upload_bytes + MULTIPART_OVERHEAD if permission else self.settings.max_json_bytes
        headers = Headers(scope=scope)
        declared = _declared_length(headers.getlist("content-length"))
        if declared == -1:
            await _answer(scope, receive, send, 400, "Bad request", "Content-Length must be one non-negative integer")
            return
        if declared is not None and declared > limit:
            await _answer(scope, receive, send, 413, "Payload too large",
                          f"the body has {declared} bytes; this route takes at most {limit}",
                          "file" if permission else "body")
            return
        if permission is not None and not await _authorised(scope, permission, send, receive):
            return
        received = 0

        async def limited() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise BodyTooLarge(limit)
            return message

        await self.app(scope, limited, send)


def _declared_length(values: Iterable[str]) -> int | None:
    """The Content-Length, None without one, -1 when malformed or contradictory."""
    values = list(values)
    if not values:
        return None
    parsed = set()
    for v in values:
        for part in v.split(","):
            part = part.strip()
            if not part.isdigit() or len(part) > 19:
                return -1
            parsed.add(int(part))
    return parsed.pop() if len(parsed) == 1 else -1


async def _answer(scope: Scope, receive: Receive, send: Send, status: int, title: str, detail: str,
                  field: str | None = None, headers: dict[str, str] | None = None) -> None:
    # the unread body is not drained: close the connection instead of reading what was refused
    response = problem_response(status, title, detail, field, headers={**(headers or {}), "Connection": "close"})
    await response(scope, receive, send)


async def _authorised(scope: Scope, permission: str, send: Send, receive: Receive) -> bool:
    """Check the request's credentials (and role) before its body is read; answer and return False if they fail."""
    from refbike.service.auth import PERMISSIONS, allowed
    from refbike.service.deps import get_current_user

    request = Request(scope)
    sessions = scope["app"].state.sessionmaker
    with sessions() as db:
        try:
            user = await get_current_user(request, db)
            if not allowed(user.role, permission):
                roles = ", ".join(sorted(PERMISSIONS[permission]))
                raise Problem(403, "Forbidden", f"role {user.role!r} may not do this (needs one of: {roles})")
        except Problem as exc:
            await _answer(scope, receive, send, exc.status, exc.title, exc.detail, exc.field, exc.headers)
            return False
    return True
