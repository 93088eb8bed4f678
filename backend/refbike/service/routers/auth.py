"""Login, logout, the current account, bearer tokens."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response
from sqlalchemy import select, update

from refbike.service import auth
from refbike.service.deps import CurrentUser, SessionDep, SettingsDep
from refbike.service.problems import Problem
from refbike.service.schemas import IdPath, LoginIn, LoginOut, PasswordChange, TokenIn, TokenOut, UserOut
from refbike.service.serializers import token_out, user_out
from refbike.store.models import ApiToken, AuditEvent, AuthSession, User, utcnow
from refbike.store.repositories import NotFound

router = APIRouter(prefix="/auth", tags=["auth"])


def _client(request: Request) -> str:
    return request.client.host if request.client else "unknown"


@router.post("/login", response_model=LoginOut, summary="Log in: sets the session cookie, returns the CSRF token",
             responses={429: {"description": "Too many failed attempts; see Retry-After"}})
def login(body: LoginIn, request: Request, response: Response, db: SessionDep, settings: SettingsDep) -> dict:
    client = _client(request)
    wait = auth.check_rate_limit(db, settings, body.username, client)
    if wait is not None:
        db.commit()
        raise Problem(429, "Too many failed logins", f"try again in {wait:.0f} s", "username",
                      headers={"Retry-After": str(int(wait) + 1)})
    user = db.scalar(select(User).where(User.username == body.username))
    if not auth.verify_password(settings, user, body.password) or user is None or not user.active:
        auth.record_failure(db, body.username, client)
        db.commit()
        raise Problem(401, "Login failed", "unknown user name or wrong password", "password")
    token, csrf = auth.create_session(db, settings, user)
    db.commit()
    max_age = int(settings.session_hours * 3600)
    response.set_cookie(auth.SESSION_COOKIE, token, max_age=max_age, httponly=True, samesite="strict",
                        secure=settings.cookie_secure, path="/")
    response.set_cookie(auth.CSRF_COOKIE, csrf, max_age=max_age, httponly=False, samesite="strict",
                        secure=settings.cookie_secure, path="/")
    return {"user": user_out(user), "csrf_token": csrf}


@router.post("/logout", status_code=204, summary="End the browser session")
def logout(request: Request, response: Response, user: CurrentUser, db: SessionDep) -> Response:
    cookie = request.cookies.get(auth.SESSION_COOKIE)
    if cookie:
        db.execute(update(AuthSession).where(AuthSession.token_hash == auth.token_hash(cookie)).values(revoked_at=utcnow()))
        db.commit()
    out = Response(status_code=204)
    out.delete_cookie(auth.SESSION_COOKIE, path="/")
    out.delete_cookie(auth.CSRF_COOKIE, path="/")
    return out


@router.get("/me", response_model=UserOut, summary="The logged-in account")
def me(user: CurrentUser) -> dict:
    return user_out(user)


@router.post("/password", status_code=204, summary="Change one's own password (ends every session and revokes every bearer token)")
def change_password(body: PasswordChange, user: CurrentUser, db: SessionDep, settings: SettingsDep) -> Response:
    me_row = db.get(User, user.id)
    if not auth.verify_password(settings, me_row, body.current_password):
        raise Problem(403, "Wrong password", "the current password is wrong", "current_password")
    me_row.password_hash = auth.hash_password(settings, body.new_password)
    auth.revoke_credentials(db, user.id)
    db.add(AuditEvent(user_id=user.id, action="password_changed", entity="user", entity_id=user.id, detail={}))
    db.commit()
    return Response(status_code=204)


@router.post("/tokens", response_model=TokenOut, status_code=201, summary="Create a bearer token for scripts (shown once)")
def create_token(body: TokenIn, user: CurrentUser, db: SessionDep) -> dict:
    token, row = auth.create_api_token(db, user, body.name, body.days)
    db.commit()
    return token_out(row, token)


@router.get("/tokens", response_model=list[TokenOut], summary="One's own bearer tokens")
def list_tokens(user: CurrentUser, db: SessionDep) -> list[dict]:
    return [token_out(t) for t in db.scalars(select(ApiToken).where(ApiToken.user_id == user.id).order_by(ApiToken.id))]


@router.delete("/tokens/{token_id}", status_code=204, summary="Revoke one of one's own tokens (kept, marked revoked)")
def revoke_token(token_id: IdPath, user: CurrentUser, db: SessionDep) -> Response:
    row = db.get(ApiToken, token_id)
    if row is None or row.user_id != user.id:
        raise NotFound(f"no token {token_id} of yours", "token_id")
    row.revoked_at = row.revoked_at or utcnow()
    db.commit()
    return Response(status_code=204)
