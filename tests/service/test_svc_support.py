"""The database fixtures of ``svc_support``: what a test writes through the app stays in its
savepoint (never committed to the shared database), and the module's world is there for each test."""

from __future__ import annotations

from typing import Any

from sqlalchemy import func, select

from refbike.service.db import make_engine
from refbike.store.models import Bicycle
from svc_support import BENCHMARK_DOC, Database, Env


def _committed_bicycles(url: str) -> int:
    """Bicycles another connection sees: only what was committed for real."""
    engine = make_engine(url)
    try:
        with engine.connect() as conn:
            return conn.scalar(select(func.count()).select_from(Bicycle))
    finally:
        engine.dispose()


def test_app_commits_stay_in_the_test_savepoint(env: Env, database: Database) -> None:
    r = env.client.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=env.h("designer"))
    assert r.status_code == 201, r.text
    assert any(b["id"] == r.json()["id"] for b in env.client.get("/api/bicycles", headers=env.h("viewer")).json())
    with env.sessions()() as db:
        assert db.get(Bicycle, r.json()["id"]) is not None
    assert _committed_bicycles(database.url) == 0


def test_world_is_seen_by_each_test_and_not_committed(env: Env, world: dict[str, Any], database: Database) -> None:
    r = env.client.get(f"/api/bicycles/{world['bike']}", headers=env.h("viewer"))
    assert r.status_code == 200, r.text
    assert _committed_bicycles(database.url) == 0
