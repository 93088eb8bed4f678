"""Accounts: no default credentials, argon2 hashes, cookie sessions with CSRF, bearer tokens, rate limit."""

from __future__ import annotations

from sqlalchemy import func, select

from refbike.store.models import User
from svc_support import PASSWORDS, Env


def test_no_default_credentials(migrated_url: str) -> None:
    from fastapi.testclient import TestClient

    from refbike.service.app import create_app
    from svc_support import test_settings

    app = create_app(test_settings(migrated_url))
    with TestClient(app) as c:
        with app.state.sessionmaker() as db:
            assert db.scalar(select(func.count()).select_from(User)) == 0
        for user, pw in (("admin", "admin"), ("admin", "password"), ("root", "root")):
            r = c.post("/api/auth/login", json={"username": user, "password": pw})
            assert r.status_code == 401 and r.json()["field"] == "password"


def test_passwords_are_argon2id(env: Env) -> None:
    with env.sessions()() as db:
        hashes = list(db.scalars(select(User.password_hash)))
    assert hashes and all(h.startswith("$argon2id$") for h in hashes)
    assert not any(pw in h for h in hashes for pw in PASSWORDS.values())


def test_cookie_session_needs_csrf_on_unsafe_requests(env: Env) -> None:
    c = env.client
    r = c.post("/api/auth/login", json={"username": "designer", "password": PASSWORDS["designer"]})
    assert r.status_code == 200
    cookie_header = r.headers.get_list("set-cookie")
    session = next(h for h in cookie_header if h.startswith("refbike_session="))
    assert "httponly" in session.lower() and "samesite=strict" in session.lower()
    csrf = r.json()["csrf_token"]
    assert c.get("/api/auth/me").json()["username"] == "designer"
    refused = c.post("/api/auth/tokens", json={"name": "x"})
    assert refused.status_code == 403 and refused.json()["field"] == "X-CSRF-Token"
    wrong = c.post("/api/auth/tokens", json={"name": "x"}, headers={"X-CSRF-Token": "wrong" + csrf[5:]})
    assert wrong.status_code == 403
    ok = c.post("/api/auth/tokens", json={"name": "x"}, headers={"X-CSRF-Token": csrf})
    assert ok.status_code == 201 and ok.json()["token"]
    # the new bearer token works without cookie or CSRF token
    c.cookies.clear()
    assert c.get("/api/auth/me", headers={"Authorization": f"Bearer {ok.json()['token']}"}).json()["username"] == "designer"


def test_logout_ends_the_session(env: Env) -> None:
    c = env.client
    csrf = c.post("/api/auth/login", json={"username": "viewer", "password": PASSWORDS["viewer"]}).json()["csrf_token"]
    jar = dict(c.cookies)
    assert c.post("/api/auth/logout", headers={"X-CSRF-Token": csrf}).status_code == 204
    c.cookies.update(jar)  # replaying the old cookie must not work
    assert c.get("/api/auth/me").status_code == 401


def test_login_attempts_are_rate_limited(env: Env) -> None:
    c = env.client
    for _ in range(env.settings.login_max_failures):
        assert c.post("/api/auth/login", json={"username": "admin", "password": "wrong-guess"}).status_code == 401
    r = c.post("/api/auth/login", json={"username": "admin", "password": PASSWORDS["admin"]})
    assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1
    # another account is not locked by the failures against this one
    assert c.post("/api/auth/login", json={"username": "viewer", "password": PASSWORDS["viewer"]}).status_code == 200


def test_bad_revoked_and_deactivated_credentials(env: Env) -> None:
    c = env.client
    assert c.get("/api/auth/me", headers={"Authorization": "Bearer nope"}).status_code == 401
    assert c.get("/api/auth/me", headers={"Authorization": "Basic abc"}).status_code == 401
    tok = c.post("/api/auth/tokens", json={"name": "t"}, headers=env.h("reviewer")).json()
    h = {"Authorization": f"Bearer {tok['token']}"}
    assert c.get("/api/auth/me", headers=h).status_code == 200
    assert c.delete(f"/api/auth/tokens/{tok['id']}", headers=env.h("reviewer")).status_code == 204
    assert c.get("/api/auth/me", headers=h).status_code == 401
    assert c.patch(f"/api/users/{env.user_ids['reviewer']}", json={"active": False}, headers=env.h("admin")).status_code == 200
    assert c.get("/api/auth/me", headers=env.h("reviewer")).status_code == 401


def test_last_admin_cannot_be_demoted(env: Env) -> None:
    r = env.client.patch(f"/api/users/{env.user_ids['admin']}", json={"role": "viewer"}, headers=env.h("admin"))
    assert r.status_code == 409 and r.json()["field"] == "role"
