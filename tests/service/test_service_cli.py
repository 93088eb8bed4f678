"""``refbike users create`` and ``refbike serve --demo`` (a real server on a loopback port)."""

from __future__ import annotations

import io
import json
import os
import re
import socket
import subprocess
import sys
import time
from contextlib import redirect_stdout
from pathlib import Path

import httpx
import pytest

from refbike.cli import main


def test_users_create_prints_a_password_that_works(db_url: str, monkeypatch) -> None:
    monkeypatch.setenv("DATABASE_URL", db_url)
    monkeypatch.setenv("REFBIKE_ARGON2_MEMORY_KIB", "1024")
    out = io.StringIO()
    with redirect_stdout(out):
        assert main(["users", "create", "first", "--role", "admin", "--json"]) == 0
    created = json.loads(out.getvalue())
    assert created["role"] == "admin" and len(created["password"]) >= 16
    with redirect_stdout(io.StringIO()):
        assert main(["users", "create", "first", "--role", "viewer"]) == 2  # taken
    from fastapi.testclient import TestClient

    from refbike.service.app import create_app
    from svc_support import test_settings

    with TestClient(create_app(test_settings(db_url))) as c:
        r = c.post("/api/auth/login", json={"username": "first", "password": created["password"]})
        assert r.status_code == 200 and r.json()["user"]["role"] == "admin"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_serve_demo(tmp_path: Path) -> None:
    port = _free_port()
    env = {k: v for k, v in os.environ.items() if k not in ("DATABASE_URL", "REFBIKE_DATABASE_URL")}
    env.update(REFBIKE_DATA_DIR=str(tmp_path / "data"))
    proc = subprocess.Popen([sys.executable, "-m", "refbike.cli", "serve", "--demo", "--port", str(port)], cwd=tmp_path,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        password = None
        deadline = time.monotonic() + 60
        while password is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            m = re.search(r"password '([^']+)'", line)
            password = m.group(1) if m else None
        assert password, "the demo did not print the admin password"
        base = f"http://127.0.0.1:{port}"
        for _ in range(100):
            try:
                if httpx.get(f"{base}/api/health", timeout=1).status_code == 200:
                    break
            except httpx.TransportError:
                time.sleep(0.1)
        with httpx.Client(base_url=base) as c:
            assert c.post("/api/auth/login", json={"username": "admin", "password": "admin"}).status_code == 401
            assert c.post("/api/auth/login", json={"username": "admin", "password": password}).status_code == 200
            names = [b["name"] for b in c.get("/api/bicycles").json()]
            assert any("Benchmark" in n for n in names) and any("steer-by-wire" in n for n in names)
            design = c.get("/api/designs").json()[0]
            cur = c.get(f"/api/designs/{design['id']}").json()["current"]
            assert cur["status"] == "solved"
            assert cur["dependent_values"]["IRyy"] == pytest.approx(0.2618, abs=1e-4)  # thesis Table 3-1
            assert cur["dependent_values"]["IFyy"] == pytest.approx(0.02594, abs=1e-5)
        assert (tmp_path / "data" / "refbike.db").exists()
    finally:
        proc.terminate()
        proc.wait(timeout=10)
