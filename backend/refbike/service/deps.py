"""FastAPI dependencies as ``Annotated`` aliases: ``SessionDep``, ``CurrentUser`` and one per permission."""

from __future__ import annotations

import hmac
from collections.abc import AsyncIterator, Callable
from typing import Annotated

from fastapi import Depends, Request
from sqlalchemy import bindparam, select
from sqlalchemy.orm import Session

from refbike.service.auth import CSRF_HEADER, PERMISSIONS, SESSION_COOKIE, allowed, token_hash
from refbike.service.problems import Problem
from refbike.service.settings import Settings
from refbike.store.models import ApiToken, AuthSession, User, utcnow

__all__ = [
    "get_settings", "get_db", "SessionDep", "SettingsDep", "CurrentUser", "require",
    "Reader", "DesignerUser", "PusherUser", "TrialsUser", "AdminUser",
]

_SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
# built once (every request runs one of them): building and cache-keying a select costs about as
# much as running it
_TOKEN_BY_HASH = select(ApiToken).where(ApiToken.token_hash == bindparam("token_hash"))
_SESSION_BY_HASH = select(AuthSession).where(AuthSession.token_hash == bindparam("token_hash"))


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_db(request: Request) -> AsyncIterator[Session]:
    """A session for the request. Async (no thread hop): creating and closing it does no waiting I/O."""
    session = request.app.state.sessionmaker()
    try:
        yield session
    except Exception:
        session.rollback()
        raise
    finally:
        session.close()


SessionDep = Annotated[Session, Depends(get_db)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


def _unauthenticated(detail: str) -> Problem:
    return Problem(401, "Not authenticated", detail, headers={"WWW-Authenticate": "Bearer"})


async def get_current_user(request: Request, db: SessionDep) -> User:
    """The user behind the bearer token or the session cookie (with its CSRF check).

    Async on purpose: one indexed read, done inline on the event loop instead of a thread-pool hop
    (under CPU load every hop waits for the GIL, which multiplied the latency of busy workers).
    """
    now = utcnow()
    auth = request.headers.get("authorization", "")
    if auth:
        scheme, _, token = auth.partition(" ")
        if scheme.lower() != "bearer" or not token.strip():
            raise _unauthenticated("Authorization must be 'Bearer <token>'")
        row = db.scalar(_TOKEN_BY_HASH, {"token_hash": token_hash(token.strip())})
        if row is None or row.revoked_at is not None or (row.expires_at is not None and row.expires_at <= now):
            raise _unauthenticated("the bearer token is unknown, revoked or expired")
        user = row.user
    else:
        cookie = request.cookies.get(SESSION_COOKIE)
        if not cookie:
            raise _unauthenticated("log in (POST /api/auth/login) or send a bearer token")
        sess = db.scalar(_SESSION_BY_HASH, {"token_hash": token_hash(cookie)})
        if sess is None or sess.revoked_at is not None or sess.expires_at <= now:
            raise _unauthenticated("the session has expired; log in again")
        if request.method not in _SAFE_METHODS:
            sent = request.headers.get(CSRF_HEADER, "")
            if not hmac.compare_digest(sent.encode(), sess.csrf_token.encode()):
                raise Problem(403, "CSRF token missing or wrong", f"send the session's CSRF token in {CSRF_HEADER}",
                              field=CSRF_HEADER)
        user = sess.user
    if not user.active:
        raise _unauthenticated("this account is deactivated")
    request.state.user = user
    return user


CurrentUser = Annotated[User, Depends(get_current_user)]


def require(permission: str) -> Callable[[User], User]:
    if permission not in PERMISSIONS:  # pragma: no cover - programming error
        raise KeyError(permission)

    async def check(user: CurrentUser) -> User:
        if not allowed(user.role, permission):
            roles = ", ".join(sorted(PERMISSIONS[permission]))
            raise Problem(403, "Forbidden", f"role {user.role!r} may not do this (needs one of: {roles})")
        return user

    check.__name__ = f"require_{permission}"
    return check


Reader = Annotated[User, Depends(require("read"))]
DesignerUser = Annotated[User, Depends(require("design"))]
PusherUser = Annotated[User, Depends(require("push"))]
TrialsUser = Annotated[User, Depends(require("trials"))]
AdminUser = Annotated[User, Depends(require("admin"))]
