"""Response headers every page and answer carries, and the API documentation behind a login.

The pages are static ES modules with no inline script, so the content security policy allows
scripts from the service itself only; plotly.js sets inline styles, hence ``style-src
'unsafe-inline'``. Swagger UI's page starts itself with an inline script, so ``/docs`` alone
allows inline script (it is behind the login unless ``docs_public`` is set).
"""

from __future__ import annotations

from fastapi import FastAPI
from starlette.datastructures import MutableHeaders
from starlette.requests import Request
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from refbike.service.problems import Problem, problem_response
from refbike.service.settings import Settings

__all__ = ["CSP", "DOCS_CSP", "SecurityHeaders", "DocsGuard", "install_middleware"]

CSP = ("default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; "
       "font-src 'self'; connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; "
       "frame-ancestors 'none'")
DOCS_CSP = CSP.replace("script-src 'self'", "script-src 'self' 'unsafe-inline'")
_HEADERS = {"x-content-type-options": "nosniff", "x-frame-options": "DENY", "referrer-policy": "no-referrer",
            "cross-origin-opener-policy": "same-origin"}


_DOCS_PATHS = frozenset({"/docs", "/redoc", "/openapi.json"})


def _is_docs(path: str, app: FastAPI) -> bool:
    """The documentation pages and the schema (their static assets, ``/docs-assets``, are public)."""
    named = {p for p in (app.docs_url, app.redoc_url, app.openapi_url, app.swagger_ui_oauth2_redirect_url) if p}
    return path in _DOCS_PATHS or path in named or path.startswith("/docs/")


class SecurityHeaders:
    """Adds the policy headers to every HTTP response (those already set by a route are kept)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        csp = DOCS_CSP if _is_docs(scope["path"], scope["app"]) else CSP

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = MutableHeaders(scope=message)
                for name, value in _HEADERS.items():
                    headers.setdefault(name, value)
                headers.setdefault("content-security-policy", csp)
            await send(message)

        await self.app(scope, receive, with_headers)


class DocsGuard:
    """``/docs``, ``/redoc`` and ``/openapi.json`` answer only a logged-in user (any role)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and _is_docs(scope["path"], scope["app"]):
            from refbike.service.deps import get_current_user

            with scope["app"].state.sessionmaker() as db:
                try:
                    await get_current_user(Request(scope), db)
                except Problem as exc:
                    await problem_response(exc.status, exc.title, exc.detail, exc.field, exc.headers)(scope, receive, send)
                    return
        await self.app(scope, receive, send)


def install_middleware(app: FastAPI, settings: Settings) -> None:
    """Body limits innermost, then the documentation guard, then the headers (on every answer)."""
    from refbike.service.limits import BodyLimits

    app.add_middleware(BodyLimits, settings=settings)
    if not settings.docs_public:
        app.add_middleware(DocsGuard)
    app.add_middleware(SecurityHeaders)
