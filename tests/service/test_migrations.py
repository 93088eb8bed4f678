"""Alembic up and down on SQLite and PostgreSQL with data preserved; models and migrations agree."""

from __future__ import annotations

from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect, text

from refbike.service.db import make_engine
from refbike.service.migrate import current_revision, downgrade, upgrade
from refbike.store.models import Base


def _rows(url: str, sql: str) -> list[tuple]:
    engine = make_engine(url)
    try:
        with engine.connect() as conn:
            return [tuple(r) for r in conn.execute(text(sql))]
    finally:
        engine.dispose()


def _exec(url: str, *statements: str) -> None:
    engine = make_engine(url)
    try:
        with engine.begin() as conn:
            for sql in statements:
                conn.execute(text(sql))
    finally:
        engine.dispose()


def _tables(url: str) -> set[str]:
    engine = make_engine(url)
    try:
        return set(inspect(engine).get_table_names())
    finally:
        engine.dispose()


def test_up_and_down_preserve_data(db_url: str) -> None:
    upgrade(db_url, "0001")
    assert current_revision(db_url) == "0001"
    assert "audit_events" not in _tables(db_url)
    _exec(db_url,
          "INSERT INTO users (id, username, password_hash, role, active, created_at) VALUES (1, 'ann', 'h', 'admin', true, '2026-01-01 00:00:00+00')",
          "INSERT INTO bicycles (id, name, head_version, created_at, created_by) VALUES (1, 'b', 1, '2026-01-01 00:00:00+00', 1)",
          "INSERT INTO bicycle_revisions (id, bicycle_id, version, document, message, created_at, created_by) "
          "VALUES (1, 1, 1, '{\"name\": \"b\", \"parameters\": {\"w\": 1.02}}', 'm', '2026-01-01 00:00:00+00', 1)",
          "INSERT INTO devices (id, name, serial_url, notes, retired, created_at) VALUES (1, 'sbw', 'loop://', '', false, '2026-01-01 00:00:00+00')")
    upgrade(db_url, "0002")
    assert current_revision(db_url) == "0002"
    assert _rows(db_url, "SELECT id, name, serial_url, version FROM devices") == [(1, "sbw", "loop://", 1)]
    assert _rows(db_url, "SELECT version, message FROM bicycle_revisions") == [(1, "m")]
    _exec(db_url, "INSERT INTO audit_events (at, user_id, action, entity, entity_id, detail) "
                  "VALUES ('2026-01-02 00:00:00+00', 1, 'x', 'device', 1, '{}')")
    downgrade(db_url, "0001")
    assert current_revision(db_url) == "0001"
    assert "audit_events" not in _tables(db_url)
    assert _rows(db_url, "SELECT id, name, serial_url FROM devices") == [(1, "sbw", "loop://")]
    assert _rows(db_url, "SELECT username FROM users") == [("ann",)]
    assert _rows(db_url, "SELECT name, head_version FROM bicycles") == [("b", 1)]
    upgrade(db_url, "head")
    assert _rows(db_url, "SELECT id, version FROM devices") == [(1, 1)]
    downgrade(db_url, "base")
    assert _tables(db_url) <= {"alembic_version"}


def test_models_match_migrations(migrated_url: str) -> None:
    engine = make_engine(migrated_url)
    try:
        with engine.connect() as conn:
            diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
    finally:
        engine.dispose()
    assert diff == []


def test_0007_keeps_gain_tables_and_adds_their_compensation(db_url: str) -> None:
    upgrade(db_url, "0006")
    _exec(db_url,
          "INSERT INTO users (id, username, password_hash, role, active, created_at) VALUES (1, 'ann', 'h', 'admin', true, '2026-01-01 00:00:00+00')",
          "INSERT INTO gain_tables (id, name, content_hash, speeds, \"F_total\", \"G\", notes, created_at, created_by) "
          "VALUES (1, 'plain', 'abc', '[1.0, 2.0]', '[[1,2,3,4],[5,6,7,8]]', '[[0,1],[0,1]]', 'n', '2026-01-01 00:00:00+00', 1)")
    upgrade(db_url, "0007")
    assert _rows(db_url, "SELECT id, name, content_hash, compensation, diagnosis_run_id FROM gain_tables") == [(1, "plain", "abc", None, None)]
    _exec(db_url, "INSERT INTO trial_gain_tables (trial_id, gain_table_id, comment, created_at) "
                  "SELECT 1, 1, '', '2026-01-01 00:00:00+00' WHERE 1 = 0")  # the table exists with its columns
    assert "trial_gain_tables" in _tables(db_url)
    downgrade(db_url, "0006")
    assert "trial_gain_tables" not in _tables(db_url)
    assert _rows(db_url, "SELECT id, name, content_hash FROM gain_tables") == [(1, "plain", "abc")]
    engine = make_engine(db_url)
    try:
        assert "compensation" not in {c["name"] for c in inspect(engine).get_columns("gain_tables")}
    finally:
        engine.dispose()
