"""Support of the service tests (imported by conftest.py and the tests).

Every database-backed test runs on SQLite and on PostgreSQL (the ``sqlite`` / ``postgresql``
parameter of the fixtures). The PostgreSQL cases skip, with the reason, only when the server
cannot be reached; each PostgreSQL database is a schema of its own in ``TEST_DATABASE_URL``
(``search_path`` set through the URL's ``options``), dropped afterwards.

How a test gets its database:

- ``env`` (most tests): one database per backend is migrated once per session (per xdist worker),
  with one account and token per role committed. Each test module opens one connection and an
  outer transaction on it; each test runs in a savepoint of that transaction, rolled back after
  the test. The app's sessions join it (``join_transaction_mode="create_savepoint"``), so a commit
  of the app releases a savepoint and a rollback of the app returns to one: nothing a test writes
  reaches another test, and no test pays for a migration.
- ``world``: one of each resource, seeded once per module inside the module's outer transaction
  (outside the tests' savepoints), so every test of the module sees it and none can change it for
  the others.
- ``own_database`` marker: the test gets a freshly migrated database of its own and a normal app
  on it, for tests whose commits must be seen by other threads or processes (job workers running
  beside requests, concurrent writers).
- ``db_url`` / ``migrated_url``: an empty / freshly migrated database for tests of the migrations
  and the command line.
"""

from __future__ import annotations

import contextlib
import os
import time
import uuid
from collections.abc import AsyncIterator, Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import quote

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import Connection, Engine, event
from sqlalchemy.orm import Session, sessionmaker

from refbike.service import auth
from refbike.service.app import create_app
from refbike.service.db import make_engine, make_sessionmaker
from refbike.service.demo_data import THESIS_PLANT
from refbike.service.deps import get_db
from refbike.service.migrate import upgrade
from refbike.service.settings import Settings
from refbike.store.models import ROLES

PG_URL = os.environ.get("TEST_DATABASE_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/test")
PASSWORDS = {role: f"{role}-password-123" for role in ROLES}
BACKENDS = ["sqlite", pytest.param("postgresql", marks=pytest.mark.postgres)]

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


@contextlib.contextmanager
def empty_database(kind: str, folder: Path) -> Iterator[str]:
    """The URL of a new empty database of ``kind`` (a file in ``folder``, or a PostgreSQL schema dropped after)."""
    if kind == "sqlite":
        yield f"sqlite:///{folder / f'refbike-{uuid.uuid4().hex[:8]}.db'}"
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


@pytest.fixture(params=BACKENDS)
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """An empty database (no tables) of either kind."""
    with empty_database(request.param, tmp_path) as url:
        yield url


@pytest.fixture
def migrated_url(db_url: str) -> str:
    upgrade(db_url)
    return db_url


def test_settings(url: str, **overrides) -> Settings:
    base = dict(database_url=url, argon2_time_cost=1, argon2_memory_kib=1024, jobs_in_process=False,
                login_max_failures=5, jobs_poll_seconds=0.05,
                cookie_secure=False, device_allow_loop=True)  # TestClient speaks plain http; pushes go to loop://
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

    def sessions(self) -> sessionmaker[Session]:
        return self.client.app.state.sessionmaker


def add_accounts(db: Session, settings: Settings) -> tuple[dict[str, str], dict[str, int]]:
    """One user (password ``PASSWORDS[role]``) and one bearer token per role: ``(tokens, user ids)``."""
    tokens, user_ids = {}, {}
    for role in ROLES:
        user = auth.create_user(db, settings, role, PASSWORDS[role], role)
        tokens[role], _ = auth.create_api_token(db, user, "tests", None)
        user_ids[role] = user.id
    return tokens, user_ids


def make_env(url: str, **overrides) -> Iterator[Env]:
    """An app on the migrated database ``url`` with its own accounts, committed for real."""
    settings = test_settings(url, **overrides)
    app = create_app(settings)
    with TestClient(app) as client:
        with app.state.sessionmaker() as db:
            tokens, user_ids = add_accounts(db, settings)
            db.commit()
        yield Env(client, settings, tokens, user_ids)


@dataclass
class Database:
    """A database migrated once per session, its accounts committed; ``engine`` can nest savepoints."""

    kind: str
    url: str
    engine: Engine
    tokens: dict[str, str]
    user_ids: dict[str, int]


def _savepoint_engine(url: str) -> Engine:
    """The app's engine for ``url``; on SQLite, the driver's own transaction handling is switched off.

    pysqlite opens transactions itself and knows nothing of SAVEPOINT; SQLAlchemy's recipe lets it
    emit BEGIN instead, so that savepoints nest as on PostgreSQL.
    """
    engine = make_engine(url)
    if engine.dialect.name == "sqlite":
        @event.listens_for(engine, "connect")
        def _no_driver_transactions(dbapi_conn, _record) -> None:
            dbapi_conn.isolation_level = None

        @event.listens_for(engine, "begin")
        def _begin(conn: Connection) -> None:
            conn.exec_driver_sql("BEGIN")
    return engine


@pytest.fixture(scope="session", params=BACKENDS)
def database(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Database]:
    """One migrated database of each kind for the whole session (each xdist worker has its own)."""
    with empty_database(request.param, tmp_path_factory.mktemp("db")) as url:
        upgrade(url)
        settings = test_settings(url)
        engine = _savepoint_engine(url)
        try:
            with make_sessionmaker(engine)() as db:
                tokens, user_ids = add_accounts(db, settings)
                db.commit()
            yield Database(request.param, url, engine, tokens, user_ids)
        finally:
            engine.dispose()


@pytest.fixture(scope="module")
def db_connection(database: Database) -> Iterator[Connection]:
    """One connection per test module, in a transaction rolled back after the module."""
    with database.engine.connect() as conn:
        outer = conn.begin()
        try:
            yield conn
        finally:
            if outer.is_active:
                outer.rollback()


@contextlib.contextmanager
def joined_env(database: Database, conn: Connection, **overrides) -> Iterator[Env]:
    """An app whose every session joins the transaction of ``conn`` through savepoints."""
    settings = test_settings(database.url, **overrides)
    app = create_app(settings)
    sessions = sessionmaker(bind=conn, join_transaction_mode="create_savepoint", expire_on_commit=False)
    app.state.sessionmaker = sessions  # the job runner and the tests open theirs from here

    async def joined_db() -> AsyncIterator[Session]:
        session = sessions()
        try:
            yield session
        except Exception:
            session.rollback()
            raise
        finally:
            session.close()

    app.dependency_overrides[get_db] = joined_db
    with TestClient(app) as client:
        yield Env(client, settings, dict(database.tokens), dict(database.user_ids))


@pytest.fixture
def env(request: pytest.FixtureRequest, database: Database) -> Iterator[Env]:
    """An app on a migrated database with one account per role; what the test writes is rolled back.

    Tests marked ``own_database`` get a freshly migrated database of their own, committed for real.
    """
    if request.node.get_closest_marker("own_database"):
        with empty_database(database.kind, request.getfixturevalue("tmp_path")) as url:
            upgrade(url)
            yield from make_env(url)
        return
    conn: Connection = request.getfixturevalue("db_connection")
    test = conn.begin_nested()
    try:
        with joined_env(database, conn) as e:
            yield e
    finally:
        if test.is_active:
            test.rollback()


@pytest.fixture(scope="module")
def world(database: Database, db_connection: Connection) -> dict[str, Any]:
    """The ids of one of each resource (``seed_world``), seeded once per module for its tests."""
    with joined_env(database, db_connection) as e:
        return seed_world(e)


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


#: a diagnosis report (contract section 4) whose best model is a motor delivering 0.85 of the command
MOTOR_REPORT: dict[str, Any] = {
    "verdict": "explained", "mismatch": [],
    "fit": {"nominal": {"weave_mm": 0.5}, "best": {"weave_mm": 0.1}},
    "ranking": [{"label": "motor_torque_gain", "explanation": "the motor delivers 0.85 of the command",
                 "delta_bic": -40.0, "error_before": 0.5, "error_after": 0.1, "errors": {},
                 "effects": [{"effect": "motor_torque_gain", "parameters": {"k": 0.85}, "ci95": {"k": [0.8, 0.9]},
                              "scope": "all"}]}],
}


def succeeded_run(env: Env, trial_ids: list[int], design_id: int, report: dict[str, Any] | None = None) -> int:
    """A diagnosis run whose job is marked succeeded with ``report`` (default :data:`MOTOR_REPORT`), as
    if the diagnosis had run: what follows a diagnosis is tested without waiting for one."""
    from refbike.store.models import DiagnosisRun, Job

    r = env.client.post("/api/diagnosis-runs", json={"trial_ids": trial_ids, "design_id": design_id}, headers=env.h("admin"))
    assert r.status_code == 202, r.text
    run_id = r.json()["id"]
    with env.sessions()() as db:
        job = db.get(Job, db.get(DiagnosisRun, run_id).job_id)
        job.status, job.progress, job.result = "succeeded", 1.0, report if report is not None else MOTOR_REPORT
        db.commit()
    return run_id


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
    done_run = succeeded_run(env, [trial["id"]], thesis_design["id"])
    return {"done_run": done_run, "thesis_design": thesis_design["id"], "bike": bike["id"], "design": design["id"], "table": table["id"], "design_table": design_table["id"],
            "design_table_hash": design_table["content_hash"], "device": device["id"], "device_name": device["name"],
            "trial": trial["id"],
            "push": push["id"], "analysis": analysis["id"], "run": run["id"], "job": job["id"]}


def poll_job(env: Env, job_id: int, until: set[str] | Callable[[dict[str, Any]], bool], timeout: float = 60,
             interval: float = 0.05) -> dict[str, Any]:
    """``GET /api/jobs/{job_id}`` as a viewer until ``until`` holds: a set of statuses, or a test of
    the job document (which may itself assert). Fails the test after ``timeout`` s with the last
    document seen."""
    done = (lambda job: job["status"] in until) if isinstance(until, set) else until
    deadline = time.monotonic() + timeout
    job: dict[str, Any] = {}
    while time.monotonic() < deadline:
        job = env.client.get(f"/api/jobs/{job_id}", headers=env.h("viewer")).json()
        if done(job):
            return job
        time.sleep(interval)
    raise AssertionError(f"job {job_id} did not reach {until} in {timeout} s: {job}")
