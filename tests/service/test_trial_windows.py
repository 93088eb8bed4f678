"""Adjusted analysis windows are kept per trial (immutable rows, newest wins) and used by the
series route and the analysis job; the migration adding them goes up and down with data kept."""

from __future__ import annotations

from sqlalchemy import inspect, text

from refbike.service.db import make_engine
from refbike.service.jobs import run_one
from refbike.service.migrate import current_revision, downgrade, upgrade
from svc_support import Env, teensy_log


def _upload(env: Env, seed: int = 0) -> int:
    r = env.client.post("/api/trials", files={"file": ("t.log", teensy_log(seed))},
                        data={"kind": "impulse", "controller": "sil", "speed_mps": "3"}, headers=env.h("reviewer"))
    assert r.status_code == 201, r.text
    return r.json()["id"]


def test_put_keeps_every_adjustment_and_the_newest_wins(env: Env) -> None:
    tid = _upload(env)
    empty = env.client.get(f"/api/trials/{tid}/windows", headers=env.h("viewer")).json()
    assert empty == {"trial_id": tid, "current": None, "history": []}
    detected = env.client.get(f"/api/plots/trials/{tid}/series", headers=env.h("viewer")).json()
    assert detected["windows_from"] == "detected" and detected["stored_windows"] is None

    r = env.client.put(f"/api/trials/{tid}/windows", json={"windows": [[20, 220]], "comment": "skip the push"}, headers=env.h("reviewer"))
    assert r.status_code == 200, r.text
    cur = r.json()["current"]
    assert cur["windows"] == [[20, 220]] and cur["comment"] == "skip the push" and cur["created_by_name"] == "reviewer"
    assert cur["originals"] == [{k: v for k, v in w.items()} for w in detected["windows"]]

    series = env.client.get(f"/api/plots/trials/{tid}/series", headers=env.h("viewer")).json()
    assert series["windows_from"] == "stored"
    assert [(w["start"], w["stop"]) for w in series["windows"]] == [(20, 220)]
    assert series["fitted"][0]["window"] == [20, 220] and len(series["fitted"][0]["t"]) == 200
    if detected["windows"] and (detected["windows"][0]["start"], detected["windows"][0]["stop"]) != (20, 220):
        assert series["windows"][0]["source"] == "manual"
        assert series["windows"][0]["original"]["start"] == detected["windows"][0]["start"]
    # the analysis job uses the kept windows too
    a = env.client.post(f"/api/trials/{tid}/analyses", json={}, headers=env.h("reviewer")).json()
    run_one(env.sessions())
    job = env.client.get(f"/api/analyses/{a['id']}", headers=env.h("viewer")).json()["job"]
    assert job["status"] == "succeeded", job
    assert [e["window"] for e in job["result"]["weave"]] == [[20, 220]]
    assert job["result"]["stored_windows_id"] == cur["id"]

    # a second adjustment wins, the first is kept; null goes back to the detected windows
    env.client.put(f"/api/trials/{tid}/windows", json={"windows": [[30, 250]]}, headers=env.h("admin"))
    back = env.client.put(f"/api/trials/{tid}/windows", json={"windows": None}, headers=env.h("reviewer")).json()
    assert [h["windows"] for h in back["history"]] == [[[20, 220]], [[30, 250]], None]
    again = env.client.get(f"/api/plots/trials/{tid}/series", headers=env.h("viewer")).json()
    assert again["windows"] == detected["windows"] and again["windows_from"] == "detected"


def test_invalid_windows_are_refused_and_not_kept(env: Env) -> None:
    tid = _upload(env, 1)
    for bad, field in (([[250, 400]], "windows.0"), ([[50, 40]], "windows.0"), ([], "windows")):
        r = env.client.put(f"/api/trials/{tid}/windows", json={"windows": bad}, headers=env.h("reviewer"))
        assert r.status_code == 422, r.text
        assert r.json()["field"] == field
    assert env.client.put(f"/api/trials/{tid}/windows", json={"windows": [[0, 10]]}, headers=env.h("viewer")).status_code == 403
    assert env.client.put("/api/trials/999999/windows", json={"windows": [[0, 10]]}, headers=env.h("reviewer")).status_code == 404
    assert env.client.get(f"/api/trials/{tid}/windows", headers=env.h("viewer")).json()["history"] == []


def _exec(url: str, *statements: str) -> None:
    engine = make_engine(url)
    try:
        with engine.begin() as conn:
            for sql in statements:
                conn.execute(text(sql))
    finally:
        engine.dispose()


def _rows(url: str, sql: str) -> list[tuple]:
    engine = make_engine(url)
    try:
        with engine.connect() as conn:
            return [tuple(r) for r in conn.execute(text(sql))]
    finally:
        engine.dispose()


def _tables(url: str) -> set[str]:
    engine = make_engine(url)
    try:
        return set(inspect(engine).get_table_names())
    finally:
        engine.dispose()


def test_migration_0003_up_and_down_keep_data(db_url: str) -> None:
    upgrade(db_url, "0002")
    _exec(db_url,
          "INSERT INTO users (id, username, password_hash, role, active, created_at) VALUES (1, 'ann', 'h', 'reviewer', true, '2026-01-01 00:00:00+00')",
          "INSERT INTO trials (id, filename, content, sha256, size, meta, review_status, created_at) "
          "VALUES (1, 't.log', 'abc', 'x', 3, '{}', 'pending', '2026-01-01 00:00:00+00')")
    upgrade(db_url, "0003")
    assert current_revision(db_url) == "0003" and "trial_windows" in _tables(db_url)
    _exec(db_url, "INSERT INTO trial_windows (trial_id, windows, originals, comment, created_at, created_by) "
                  "VALUES (1, '[[1, 2]]', '[]', 'c', '2026-01-02 00:00:00+00', 1)")
    assert _rows(db_url, "SELECT trial_id, comment FROM trial_windows") == [(1, "c")]
    downgrade(db_url, "0002")
    assert current_revision(db_url) == "0002" and "trial_windows" not in _tables(db_url)
    assert _rows(db_url, "SELECT filename FROM trials") == [("t.log",)]
    upgrade(db_url, "head")
    assert "trial_windows" in _tables(db_url)
