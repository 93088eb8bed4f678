"""Accounts (admin only). Accounts are never deleted: deactivate them."""

from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy import func, select

from refbike.service import auth
from refbike.service.deps import AdminUser, SessionDep, SettingsDep
from refbike.service.problems import Problem
from refbike.service.schemas import IdPath, UserIn, UserOut, UserPatch
from refbike.service.serializers import user_out
from refbike.store.models import AuditEvent, User
from refbike.store.repositories import NotFound

router = APIRouter(prefix="/users", tags=["users"])


@router.get("", response_model=list[UserOut], summary="List accounts")
def list_users(_: AdminUser, db: SessionDep) -> list[dict]:
    return [user_out(u) for u in db.scalars(select(User).order_by(User.id))]


@router.post("", response_model=UserOut, status_code=201, summary="Create an account")
def create_user(body: UserIn, admin: AdminUser, db: SessionDep, settings: SettingsDep) -> dict:
    if db.scalar(select(User.id).where(func.lower(User.username) == body.username.lower())) is not None:
        raise Problem(409, "Conflict", f"user name {body.username!r} is taken", "username")
    user = auth.create_user(db, settings, body.username, body.password, body.role)
    db.add(AuditEvent(user_id=admin.id, action="user_created", entity="user", entity_id=user.id, detail={"role": body.role}))
    db.commit()
    return user_out(user)


@router.get("/{user_id}", response_model=UserOut, summary="One account")
def get_user(user_id: IdPath, _: AdminUser, db: SessionDep) -> dict:
    user = db.get(User, user_id)
    if user is None:
        raise NotFound(f"no user {user_id}", "user_id")
    return user_out(user)


@router.patch("/{user_id}", response_model=UserOut, summary="Change role, activity or password")
def patch_user(user_id: IdPath, body: UserPatch, admin: AdminUser, db: SessionDep, settings: SettingsDep) -> dict:
    user = db.get(User, user_id)
    if user is None:
        raise NotFound(f"no user {user_id}", "user_id")
    old = {"role": user.role, "active": user.active}
    losing_admin = user.role == "admin" and ((body.role not in (None, "admin")) or body.active is False)
    if losing_admin:
        admins = db.scalar(select(func.count()).select_from(User).where(User.role == "admin", User.active.is_(True)))
        if (admins or 0) <= 1:
            raise Problem(409, "Conflict", "this is the last active admin", "role" if body.role else "active")
    if body.role is not None:
        user.role = body.role
    if body.active is not None:
        user.active = body.active
    if body.password is not None:
        user.password_hash = auth.hash_password(settings, body.password)
    if body.active is False or body.password is not None:
        auth.revoke_credentials(db, user.id)
    db.add(AuditEvent(user_id=admin.id, action="user_changed", entity="user", entity_id=user.id,
                      detail={"old": old, "password_changed": body.password is not None}))
    db.commit()
    return user_out(user)
