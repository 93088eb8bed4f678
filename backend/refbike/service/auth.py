"""Passwords (argon2id), server-side sessions and bearer tokens, login rate limiting, roles.

A browser session is a random token in an HttpOnly SameSite=Strict cookie; the table holds only its
sha256. Unsafe requests made with the cookie must carry the session's CSRF token in the
``X-CSRF-Token`` header (it is given by the login answer and in a readable ``refbike_csrf``
cookie). Scripts use ``Authorization: Bearer <token>`` instead and need no CSRF token.
"""

from __future__ import annotations

import hashlib
import secrets
from datetime import timedelta
from functools import lru_cache

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from sqlalchemy import delete, func, select, update
from sqlalchemy.orm import Session

from refbike.service.settings import Settings
from refbike.store.models import ROLES, ApiToken, AuthSession, LoginFailure, User, utcnow

__all__ = [
    "SESSION_COOKIE", "CSRF_COOKIE", "CSRF_HEADER", "PERMISSIONS", "allowed",
    "hash_password", "verify_password", "new_token", "token_hash", "random_password",
    "create_user", "create_session", "create_api_token", "revoke_credentials", "check_rate_limit", "record_failure",
]

SESSION_COOKIE = "refbike_session"
CSRF_COOKIE = "refbike_csrf"
CSRF_HEADER = "X-CSRF-Token"

#: what each role may do (admin: everything)
PERMISSIONS: dict[str, frozenset[str]] = {
    "read": frozenset(ROLES),
    "design": frozenset({"admin", "designer"}),  # bicycles, reference designs, gain tables, studies
    "push": frozenset({"admin", "designer"}),  # devices and gain-table pushes
    "trials": frozenset({"admin", "reviewer"}),  # trial uploads, reviews, analyses, diagnosis runs
    "admin": frozenset({"admin"}),  # accounts
}


def allowed(role: str, permission: str) -> bool:
    return role in PERMISSIONS[permission]


@lru_cache(maxsize=8)
def _hasher(time_cost: int, memory_kib: int) -> PasswordHasher:
    return PasswordHasher(time_cost=time_cost, memory_cost=memory_kib, parallelism=1)


def hasher(settings: Settings) -> PasswordHasher:
    return _hasher(settings.argon2_time_cost, settings.argon2_memory_kib)


def hash_password(settings: Settings, password: str) -> str:
    return hasher(settings).hash(password)


_DUMMY: dict[tuple[int, int], str] = {}


def verify_password(settings: Settings, user: User | None, password: str) -> bool:
    """Check ``password``; without a user, spend the same time on a dummy hash (no user oracle)."""
    ph = hasher(settings)
    if user is None:
        key = (settings.argon2_time_cost, settings.argon2_memory_kib)
        if key not in _DUMMY:
            _DUMMY[key] = ph.hash(secrets.token_urlsafe(16))
        try:
            ph.verify(_DUMMY[key], password)
        except (VerificationError, InvalidHashError):
            pass
        return False
    try:
        ph.verify(user.password_hash, password)
    except (VerificationError, InvalidHashError):
        return False
    if ph.check_needs_rehash(user.password_hash):
        user.password_hash = ph.hash(password)
    return True


def new_token() -> str:
    return secrets.token_urlsafe(32)


def token_hash(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def random_password() -> str:
    return secrets.token_urlsafe(15)


def create_user(db: Session, settings: Settings, username: str, password: str, role: str) -> User:
    if role not in ROLES:
        raise ValueError(f"role: must be one of {', '.join(ROLES)}, got {role!r}")
    if len(password) < 10:
        raise ValueError("password: must have at least 10 characters")
    user = User(username=username, password_hash=hash_password(settings, password), role=role, active=True)
    db.add(user)
    db.flush()
    return user


def create_session(db: Session, settings: Settings, user: User) -> tuple[str, str]:
    """Open a browser session; returns ``(cookie token, csrf token)``."""
    token, csrf = new_token(), new_token()
    db.add(AuthSession(token_hash=token_hash(token), csrf_token=csrf, user_id=user.id,
                       expires_at=utcnow() + timedelta(hours=settings.session_hours)))
    return token, csrf


def create_api_token(db: Session, user: User, name: str, days: float | None) -> tuple[str, ApiToken]:
    token = new_token()
    row = ApiToken(token_hash=token_hash(token), name=name, user_id=user.id,
                   expires_at=utcnow() + timedelta(days=days) if days else None)
    db.add(row)
    db.flush()
    return token, row


def revoke_credentials(db: Session, user_id: int) -> None:
    """End every session and revoke every bearer token of a user (password change, deactivation)."""
    now = utcnow()
    for table in (AuthSession, ApiToken):
        db.execute(update(table).where(table.user_id == user_id, table.revoked_at.is_(None)).values(revoked_at=now))


def check_rate_limit(db: Session, settings: Settings, username: str, client: str) -> float | None:
    """Seconds to wait before this login may be tried, else None.

    Three counts over the window: failures of this user name from this client address
    (``login_max_failures``), of this address over every name (4x that: one address guessing many
    names) and of this name over every address (``login_user_max_failures``, much higher). The
    first is the lockout; since it is per address, five wrong guesses from one address do not
    lock the account's owner out everywhere, and the third still slows a guesser with many addresses.
    """
    since = utcnow() - timedelta(seconds=settings.login_window_seconds)
    db.execute(delete(LoginFailure).where(LoginFailure.at < since))
    recent = select(func.count(), func.min(LoginFailure.at)).where(LoginFailure.at >= since)
    limits = (
        (LoginFailure.username == username) & (LoginFailure.client == client), settings.login_max_failures), (
        LoginFailure.client == client, 4 * settings.login_max_failures), (
        LoginFailure.username == username, settings.login_user_max_failures)
    for where, limit in limits:
        count, oldest = db.execute(recent.where(where)).one()
        if (count or 0) >= limit:
            wait = settings.login_window_seconds - (utcnow() - oldest).total_seconds() if oldest else settings.login_window_seconds
            return max(1.0, wait)
    return None


def record_failure(db: Session, username: str, client: str) -> None:
    db.add(LoginFailure(username=username[:64], client=client[:64]))
