"""Issue 14 items 4, 5, 10 and 12: bodies bounded before anything reads them, CPU work off the
event loop, the login lockout, security headers, case-insensitive user names, gain-table rows,
Secure cookies and the API documentation behind a login."""

from __future__ import annotations

import asyncio
import concurrent.futures
import re
import time
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError

from refbike.service.pages import FRONTEND_DIR
from refbike.store.models import StoredTrial as Trial
from refbike.store.models import User
from svc_support import BENCHMARK_DOC, PASSWORDS, Env, make_env, teensy_log

MiB = 1024 * 1024


# --- item 4: bodies -----------------------------------------------------------------------------
class Harness:
    """Call the ASGI app directly with a body that streams ``total`` bytes in 1 MiB chunks,
    counting what the application pulled."""

    def __init__(self, app, method: str, path: str, headers: dict[str, str], total: int, prefix: bytes = b"") -> None:
        self.app, self.total, self.pulled, self.prefix = app, total, 0, prefix
        self.scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1", "method": method,
                      "scheme": "http", "path": path, "raw_path": path.encode(), "query_string": b"", "root_path": "",
                      "headers": [(k.lower().encode(), v.encode()) for k, v in headers.items()],
                      "client": ("127.0.0.1", 5000), "server": ("testserver", 80)}
        self.status: int | None = None
        self.body = b""

    async def receive(self):
        chunk = min(MiB, self.total - self.pulled)
        body = (self.prefix + b"x" * chunk)[:chunk] if self.pulled == 0 else b"x" * chunk
        self.pulled += chunk
        return {"type": "http.request", "body": body, "more_body": self.pulled < self.total}

    async def send(self, message) -> None:
        if message["type"] == "http.response.start":
            self.status = message["status"]
        elif message["type"] == "http.response.body":
            self.body += message.get("body", b"")

    def run(self) -> Harness:
        _run(self.app(self.scope, self.receive, self.send))
        return self


def _run(coro):
    """``asyncio.run`` in a thread of its own: a Playwright test earlier on the same xdist worker may
    leave an event loop running in this thread, where ``asyncio.run`` refuses to start."""
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        return pool.submit(asyncio.run, coro).result()


def _count(env: Env, model) -> int:
    with env.sessions()() as db:
        return db.scalar(select(func.count()).select_from(model))


def test_declared_huge_bodies_refused_unread(env: Env) -> None:
    app = env.client.app
    for path, headers in (("/api/trials", {"content-type": "multipart/form-data; boundary=x"}),
                          ("/api/trials", {"content-type": "multipart/form-data; boundary=x", **env.h("admin")}),
                          ("/api/bicycles", {"content-type": "application/json"})):
        h = Harness(app, "POST", path, {**headers, "content-length": str(300 * MiB)}, 300 * MiB).run()
        assert h.status == 413 and h.pulled == 0, (path, h.status, h.pulled)
    bad = Harness(app, "POST", "/api/bicycles", {"content-length": "12, 13"}, 13).run()
    assert bad.status == 400 and bad.pulled == 0


def test_anonymous_upload_refused_before_its_body_is_read(env: Env) -> None:
    h = Harness(env.client.app, "POST", "/api/trials", {"content-type": "multipart/form-data; boundary=x"}, 300 * MiB).run()
    assert h.status == 401 and h.pulled == 0
    viewer = Harness(env.client.app, "POST", "/api/trials",
                     {"content-type": "multipart/form-data; boundary=x", **env.h("viewer")}, 300 * MiB).run()
    assert viewer.status == 403 and viewer.pulled == 0


@pytest.mark.parametrize("path, ctype", [("/api/trials", "multipart/form-data; boundary=x"),
                                         ("/api/bicycles", "application/json"),
                                         ("/api/devices", "application/json")])
def test_streamed_bodies_stop_at_the_limit(env: Env, path: str, ctype: str) -> None:
    """Chunked (no Content-Length): the body is refused as soon as it passes the route's limit."""
    limit = env.settings.max_upload_bytes if path == "/api/trials" else env.settings.max_json_bytes
    prefix = (b'--x\r\nContent-Disposition: form-data; name="file"; filename="big.log"\r\n'
              b"Content-Type: application/octet-stream\r\n\r\n") if path == "/api/trials" else b'{"name": "'
    h = Harness(env.client.app, "POST", path, {"content-type": ctype, **env.h("admin")}, 300 * MiB, prefix).run()
    assert h.status == 413, (h.status, h.body[:200])
    assert h.pulled <= limit + 64 * 1024 + MiB, h.pulled
    assert _count(env, Trial) == 0


def test_small_limits_are_settings(migrated_url: str) -> None:
    for env in make_env(migrated_url, max_upload_bytes=50_000, max_json_bytes=2_000):
        c, h = env.client, env.h("admin")
        assert c.post("/api/trials", files={"file": ("t.log", teensy_log(0, rows=1000))}, headers=h).status_code == 413
        assert c.post("/api/trials", files={"file": ("t.log", teensy_log(0, rows=100))}, headers=h).status_code == 201
        r = c.post("/api/bicycles", json={"document": {**BENCHMARK_DOC, "notes": "x" * 3000}}, headers=h)
        assert r.status_code == 413 and r.json()["field"] == "body"
        assert c.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=h).status_code == 201


# --- item 5: CPU work off the event loop --------------------------------------------------------
async def _health_while(app, busy) -> tuple[float, float]:
    """(longest /api/health answer, duration of ``busy``) with both on one event loop."""
    transport = httpx.ASGITransport(app=app)
    async with httpx.AsyncClient(transport=transport, base_url="http://t") as client:
        t0 = time.perf_counter()
        task = asyncio.create_task(busy(client))
        await asyncio.sleep(0.05)
        worst = 0.0
        while not task.done():
            s = time.perf_counter()
            r = await client.get("/api/health")
            assert r.status_code == 200
            worst = max(worst, time.perf_counter() - s)
            await asyncio.sleep(0.01)
        response = await task
        assert response.status_code < 300, response.text
        return worst, time.perf_counter() - t0


@pytest.mark.slow
@pytest.mark.own_database  # requests run at once: each needs its own connection
def test_health_answers_during_a_big_upload_and_a_sweep(env: Env) -> None:
    big = teensy_log(7, rows=150_000)  # ~15 MB: seconds of parsing
    h = env.h("reviewer")

    async def upload(client):
        return await client.post("/api/trials", files={"file": ("big.log", big)}, headers=h)

    worst, took = _run(_health_while(env.client.app, upload))
    # pyarrow parses this in about 0.3 s on a quiet machine: health must still answer within half of it
    # (the deterministic off-the-loop checks are test_sweeps_and_parsing_run_off_the_event_loop)
    assert worst < 0.5 * took, (worst, took)
    bike = env.client.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=env.h("admin")).json()

    async def sweeps(client):  # four uncached sweeps of MAX_SPEEDS speeds
        answers = await asyncio.gather(*(client.get(f"/api/bicycles/{bike['id']}/eigenvalues", headers=h,
                                                    params={"speeds": f"0:{10 + i}:2000"}) for i in range(4)))
        return max(answers, key=lambda r: r.status_code)

    worst, took = _run(_health_while(env.client.app, sweeps))
    assert worst < 0.5 * took, (worst, took)


def test_sweeps_and_parsing_run_off_the_event_loop(env: Env, monkeypatch) -> None:
    """Deterministic half of the check above: the heavy calls find no running event loop in their thread."""
    from refbike.service.routers import bicycles, trials

    on_loop: dict[str, bool] = {}

    def spy(name, fn):
        def wrapped(*args, **kwargs):
            try:
                asyncio.get_running_loop()
                on_loop[name] = True
            except RuntimeError:
                on_loop[name] = False
            return fn(*args, **kwargs)
        return wrapped

    monkeypatch.setattr(bicycles, "eigen_doc", spy("sweep", bicycles.eigen_doc))
    monkeypatch.setattr(trials, "store_trial", spy("upload", trials.store_trial))
    c, h = env.client, env.h("admin")
    bike = c.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=h).json()
    assert c.get(f"/api/bicycles/{bike['id']}/eigenvalues", params={"speeds": "0:10:7"}, headers=h).status_code == 200
    assert c.post("/api/trials", files={"file": ("t.log", teensy_log(11))}, headers=h).status_code == 201
    assert on_loop == {"sweep": False, "upload": False}


def test_eigen_cache_keys_are_normalised(env: Env) -> None:
    c, h = env.client, env.h("viewer")
    bike = c.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=env.h("admin")).json()
    cache = c.app.state.eigen_cache
    for speeds in ("0:10:3", "0,5,10", "-0,5,10", "0.0,5.0,1e1"):
        assert c.get(f"/api/bicycles/{bike['id']}/eigenvalues", params={"speeds": speeds}, headers=h).status_code == 200
    assert len(cache) == 1 and cache.misses == 1
    r = c.get(f"/api/bicycles/{bike['id']}/eigenvalues", params={"speeds": "0:10:100000"}, headers=h)
    assert r.status_code == 422 and r.json()["field"] == "speeds"


# --- item 10: login -----------------------------------------------------------------------------
def test_lockout_is_per_address(env: Env) -> None:
    attacker = env.client
    victim = TestClient(env.client.app, client=("192.0.2.7", 40000))
    for _ in range(env.settings.login_max_failures):
        assert attacker.post("/api/auth/login", json={"username": "viewer", "password": "wrong-guess"}).status_code == 401
    assert attacker.post("/api/auth/login", json={"username": "viewer", "password": PASSWORDS["viewer"]}).status_code == 429
    # forging the address changes nothing (no proxy is trusted by the app or by uvicorn)
    forged = attacker.post("/api/auth/login", json={"username": "viewer", "password": PASSWORDS["viewer"]},
                           headers={"X-Forwarded-For": "203.0.113.9"})
    assert forged.status_code == 429
    assert victim.post("/api/auth/login", json={"username": "viewer", "password": PASSWORDS["viewer"]}).status_code == 200


def test_a_name_guessed_from_many_addresses_backs_off(migrated_url: str) -> None:
    for env in make_env(migrated_url, login_max_failures=2, login_user_max_failures=6):
        for i in range(3):
            c = TestClient(env.client.app, client=(f"192.0.2.{i + 1}", 40000))
            for _ in range(2):
                assert c.post("/api/auth/login", json={"username": "admin", "password": "nope-nope"}).status_code == 401
        fresh = TestClient(env.client.app, client=("192.0.2.99", 40000))
        assert fresh.post("/api/auth/login", json={"username": "admin", "password": PASSWORDS["admin"]}).status_code == 429


def test_uvicorn_trusts_forwarded_headers_only_from_named_proxies(monkeypatch) -> None:
    from refbike.service.server import _config

    monkeypatch.delenv("REFBIKE_TRUSTED_PROXIES", raising=False)
    monkeypatch.delenv("FORWARDED_ALLOW_IPS", raising=False)
    assert _config("127.0.0.1", 8000, "info", False).proxy_headers is False
    monkeypatch.setenv("REFBIKE_TRUSTED_PROXIES", '["10.0.0.5"]')
    cfg = _config("127.0.0.1", 8000, "info", False)
    assert cfg.proxy_headers is True and cfg.forwarded_allow_ips == "10.0.0.5"


# --- item 12 ------------------------------------------------------------------------------------
def test_pages_have_no_inline_script() -> None:
    html = (Path(FRONTEND_DIR) / "index.html").read_text()
    scripts = re.findall(r"<script\b([^>]*)>(.*?)</script>", html, flags=re.S | re.I)
    assert scripts and all("src=" in attrs and not body.strip() for attrs, body in scripts)
    assert not re.search(r"\son[a-z]+\s*=", html, flags=re.I)


@pytest.mark.parametrize("path", ["/", "/js/app.js", "/api/health", "/api/nope", "/api/auth/me"])
def test_security_headers_everywhere(env: Env, path: str) -> None:
    r = env.client.get(path)
    csp = r.headers["content-security-policy"]
    assert r.headers["x-content-type-options"] == "nosniff"
    assert "frame-ancestors 'none'" in csp
    script_src = re.search(r"script-src ([^;]*)", csp).group(1)
    assert "unsafe-inline" not in script_src and "unsafe-eval" not in script_src


def test_usernames_unique_whatever_their_case(env: Env) -> None:
    c, h = env.client, env.h("admin")
    for name in ("Viewer", "VIEWER", "viEwer"):
        r = c.post("/api/users", json={"username": name, "password": "long-enough-pw", "role": "viewer"}, headers=h)
        assert r.status_code == 409 and r.json()["field"] == "username"
    with env.sessions()() as db:  # the database refuses it too (a second writer, the CLI)
        db.add(User(username="ADMIN", password_hash="x", role="viewer", active=True))
        with pytest.raises(IntegrityError):
            db.commit()
        db.rollback()
        assert db.scalar(select(func.count()).select_from(User)) == 4


def test_gain_tables_longer_than_the_device_refused(env: Env) -> None:
    from device_bridge.table import MAX_ROWS

    n = MAX_ROWS + 1
    body = {"name": "long", "speeds": [1 + i * 0.01 for i in range(n)], "F_total": [[1, 2, 3, 4]] * n, "G": [[0.1, 0.2]] * n}
    r = env.client.post("/api/gain-tables", json=body, headers=env.h("designer"))
    assert r.status_code == 422 and r.json()["field"].startswith("speeds"), r.text
    ok = {k: (v[:MAX_ROWS] if isinstance(v, list) else v) for k, v in body.items()}
    assert env.client.post("/api/gain-tables", json=ok, headers=env.h("designer")).status_code == 201


def test_cookies_secure_by_default(migrated_url: str, monkeypatch) -> None:
    from refbike.service.settings import Settings

    monkeypatch.delenv("REFBIKE_COOKIE_SECURE", raising=False)
    assert Settings().cookie_secure is True
    for env in make_env(migrated_url, cookie_secure=True):
        r = env.client.post("/api/auth/login", json={"username": "viewer", "password": PASSWORDS["viewer"]})
        cookies = r.headers.get_list("set-cookie")
        assert len(cookies) == 2 and all("secure" in c.lower().split("; ") for c in cookies)


def test_demo_serves_plain_http_cookies(monkeypatch, tmp_path) -> None:
    import argparse
    import os

    from refbike.cli import serve

    seen = {}
    for name in ("REFBIKE_COOKIE_SECURE", "REFBIKE_DATA_DIR"):  # set, then removed: undone to "absent" after the test
        monkeypatch.setenv(name, "placeholder")
        monkeypatch.delenv(name)
    monkeypatch.setattr("refbike.service.server.serve", lambda *a, **k: seen.setdefault("env", os.environ.get("REFBIKE_COOKIE_SECURE")))
    monkeypatch.setattr(serve, "start_extra_processes", lambda *a: ([], "socket://127.0.0.1:5760"))
    args = argparse.Namespace(data_dir=str(tmp_path), demo=True, no_migrate=False, host="127.0.0.1", port=0, workers=1)
    serve.run(args)
    assert seen["env"] == "false"


def test_docs_behind_login(env: Env) -> None:
    c = env.client
    for path in ("/docs", "/openapi.json"):
        assert c.get(path).status_code == 401, path
        assert c.get(path, headers=env.h("viewer")).status_code == 200, path


def test_docs_public_by_setting(migrated_url: str) -> None:
    for public in make_env(migrated_url, docs_public=True):
        assert public.client.get("/openapi.json").status_code == 200
