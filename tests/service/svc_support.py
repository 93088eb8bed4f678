"""Support of the service tests (imported by conftest.py and the tests): every database-backed test runs on SQLite and on PostgreSQL.

PostgreSQL isolation: each test gets its own schema (``search_path`` set through the URL's
``options``), dropped afterwards, so nothing is left in the shared database. The PostgreSQL cases
skip, with the reason, only when the server cannot be reached.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import quote

import pytest
from fastapi.testclient import TestClient

from refbike.service.demo_data import THESIS_PLANT
from refbike.service import auth
from refbike.service.app import create_app
from refbike.service.db import make_engine, make_sessionmaker
from refbike.service.migrate import upgrade
from refbike.service.settings import Settings
from refbike.store.models import ROLES

PG_URL = os.environ.get("TEST_DATABASE_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test")
PASSWORDS = {role: f"{role}-password-123" for role in ROLES}

_pg_state: dict[str, str | None] = {}


def pg_unreachable_reason() -> str | None:
    """None if the PostgreSQL test server answers, else why not (cached)."""
    if "reason" not in _pg_state:
        import psycopg
        from sqlalchemy.engine import make_url

        u = make_url(PG_URL)
        try:
            with psycopg.connect(host=u.host, port=u.port or 5432, user=u.username, password=u.password,
                                 dbname=u.database, connect_timeout=3):
                pass
            _pg_state["reason"] = None
        except Exception as exc:  # any failure to connect means: skip with this reason
            _pg_state["reason"] = f"PostgreSQL at {u.render_as_string(hide_password=True)} unreachable: {exc}".strip()
    return _pg_state["reason"]


def _pg_exec(sql: str) -> None:
    engine = make_engine(PG_URL)
    try:
        with engine.begin() as conn:
            conn.exec_driver_sql(sql)
    finally:
        engine.dispose()


@pytest.fixture(params=["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)])
def db_url(request: pytest.FixtureRequest, tmp_path) -> Iterator[str]:
    """An empty database (no tables) of either kind."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'refbike-test.db'}"
        return
    reason = pg_unreachable_reason()
    if reason:
        pytest.skip(reason)
    schema = f"t_{uuid.uuid4().hex[:16]}"
    _pg_exec(f'CREATE SCHEMA "{schema}"')
    sep = "&" if "?" in PG_URL else "?"
    try:
        yield f"{PG_URL}{sep}options={quote(f'-csearch_path={schema}')}"
    finally:
        _pg_exec(f'DROP SCHEMA "{schema}" CASCADE')


@pytest.fixture
def migrated_url(db_url: str) -> str:
    upgrade(db_url)
    return db_url


def test_settings(url: str, **overrides) -> Settings:
    base = dict(database_url=url, argon2_time_cost=1, argon2_memory_kib=1024, jobs_in_process=False,
                login_max_failures=5, jobs_poll_seconds=0.05)
    base.update(overrides)
    return Settings(**base)


test_settings.__test__ = False  # type: ignore[attr-defined]


@dataclass
class Env:
    """A running app with one account (and bearer token) per role."""

    client: TestClient
    settings: Settings
    tokens: dict[str, str] = field(default_factory=dict)
    user_ids: dict[str, int] = field(default_factory=dict)

    def h(self, role: str | None) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.tokens[role]}"} if role else {}

    def sessions(self):
        return self.client.app.state.sessionmaker


def make_env(url: str, **overrides) -> Iterator[Env]:
    settings = test_settings(url, **overrides)
    app = create_app(settings)
    with TestClient(app) as client:
        env = Env(client, settings)
        with app.state.sessionmaker() as db:
            for role in ROLES:
                user = auth.create_user(db, settings, role, PASSWORDS[role], role)
                token, _ = auth.create_api_token(db, user, "tests", None)
                env.tokens[role], env.user_ids[role] = token, user.id
            db.commit()
        yield env


@pytest.fixture
def env(migrated_url: str) -> Iterator[Env]:
    yield from make_env(migrated_url)


BENCHMARK_DOC = {
    "name": "Benchmark bicycle",
    "parameters": {"w": 1.02, "c": 0.08, "lam": 0.3141592653589793, "g": 9.81, "rR": 0.3, "mR": 2.0, "IRxx": 0.0603,
                   "IRyy": 0.12, "xB": 0.3, "zB": -0.9, "mB": 85.0, "IBxx": 9.2, "IBxz": 2.4, "IByy": 11.0, "IBzz": 2.8,
                   "xH": 0.9, "zH": -0.7, "mH": 4.0, "IHxx": 0.05892, "IHxz": -0.00756, "IHyy": 0.06, "IHzz": 0.00708,
                   "rF": 0.35, "mF": 3.0, "IFxx": 0.1405, "IFyy": 0.28},
}

TEENSY_HEADER = ("sil_command,speed,lean_angle,lean_rate,hand_angle,fork_angle,fork_rate,lean_torque,hand_torque,"
                 "x_acceleration,y_acceleration,command_fork,command_hand")


def teensy_log(seed: int = 0, rows: int = 300) -> bytes:
    """A small synthetic Teensy log (13 columns, 100 Hz); ``seed`` makes the bytes differ."""
    import math

    lines = [TEENSY_HEADER]
    for i in range(rows):
        t = i / 100
        lean_rate = math.exp(-2 * t) * math.sin(8 * t) * 0.3
        lines.append(",".join(f"{x:.5f}" for x in (0.01, 3.0 + seed * 1e-5, 0.01 * lean_rate, lean_rate, 0.0, 0.002, 0.01,
                                                   0.0, 0.05, 0.1, 0.2, 0.0, 0.0)))
    return ("\n".join(lines) + "\n").encode()


def confirmed_push(device: dict[str, Any], table: dict[str, Any]) -> dict[str, Any]:
    """A push request that names the device and the table, as the confirm dialog does."""
    return {"gain_table_id": table["id"], "confirm_device": device["name"], "confirm_table_hash": table["content_hash"][:12]}


def seed_world(env: Env) -> dict[str, Any]:
    """One of each resource, made by the admin."""
    c, h = env.client, env.h("admin")
    bike = c.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=h).json()
    design = c.post("/api/designs", json={"name": "d", "bicycle_id": bike["id"], "changes": {"c": 0.07},
                                         "dependent": ["IRyy", "IBxx", "IBxz", "IFyy", "zB", "xB"], "solve_at": 5.0},
                    headers=h).json()
    table = c.post("/api/gain-tables", json={"name": "t", "speeds": [1.0, 2.0], "F_total": [[1, 2, 3, 4], [5, 6, 7, 8]],
                                             "G": [[0.1, 0.2], [0.3, 0.4]]}, headers=h).json()
    thesis = c.post("/api/bicycles", json={"document": THESIS_PLANT}, headers=h).json()
    thesis_design = c.post("/api/designs", json={"name": "thesis", "bicycle_id": thesis["id"], "changes": {"c": 0.0763},
                                                "dependent": ["IRyy", "IBxx", "IBxz", "IFyy", "zB"], "solve_at": "each_speed"},
                           headers=h).json()
    design_table = c.post("/api/gain-tables/from-design", json={"name": "from design", "design_id": thesis_design["id"]},
                          headers=h).json()
    device = c.post("/api/devices", json={"name": "bike", "serial_url": "loop://"}, headers=h).json()
    trial = c.post("/api/trials", files={"file": ("t.log", teensy_log(0))}, data={"kind": "impulse", "controller": "sil",
                                                                                  "speed_mps": "3"}, headers=h).json()
    push = c.post(f"/api/devices/{device['id']}/pushes", json=confirmed_push(device, design_table), headers=h).json()
    analysis = c.post(f"/api/trials/{trial['id']}/analyses", json={}, headers=h).json()
    run = c.post("/api/diagnosis-runs", json={"trial_ids": [trial["id"]], "design_id": design["id"]}, headers=h).json()
    job = c.post("/api/jobs", json={"kind": "sensitivity", "params": {"bicycle_id": bike["id"], "speeds": [4.0]}}, headers=h).json()
    return {"bike": bike["id"], "design": design["id"], "table": table["id"], "design_table": design_table["id"],
            "design_table_hash": design_table["content_hash"], "device": device["id"], "device_name": device["name"],
            "trial": trial["id"],
            "push": push["id"], "analysis": analysis["id"], "run": run["id"], "job": job["id"]}


