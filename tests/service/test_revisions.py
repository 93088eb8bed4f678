"""Immutable revisions: history, diff, restore, and 409 instead of a silent overwrite."""

from __future__ import annotations

import copy
import threading

import pytest
from fastapi.testclient import TestClient

from svc_support import BENCHMARK_DOC, Env


def _doc(**changes):
    doc = copy.deepcopy(BENCHMARK_DOC)
    doc["parameters"].update(changes)
    return doc


def test_edit_history_diff_restore(env: Env) -> None:
    c, h = env.client, env.h("designer")
    bike = c.post("/api/bicycles", json={"document": BENCHMARK_DOC, "message": "first"}, headers=h).json()
    bid = bike["id"]
    assert bike["head_version"] == 1 and bike["current"]["document"]["parameters"]["c"] == 0.08
    r = c.put(f"/api/bicycles/{bid}", json={"base_version": 1, "document": _doc(c=0.07), "message": "shorter trail"}, headers=h)
    assert r.status_code == 200 and r.json()["version"] == 2
    history = c.get(f"/api/bicycles/{bid}/revisions", headers=h).json()
    assert [rev["version"] for rev in history] == [1, 2]
    assert history[0]["document"]["parameters"]["c"] == 0.08  # the old revision is untouched
    diff = c.get(f"/api/bicycles/{bid}/diff", params={"from": 1, "to": 2}, headers=h).json()
    assert diff["changes"]["parameters"] == {"c": {"from": 0.08, "to": 0.07}}
    restored = c.post(f"/api/bicycles/{bid}/restore", json={"version": 1, "base_version": 2}, headers=h).json()
    assert restored["version"] == 3 and restored["restored_from"] == 1
    assert restored["document"] == history[0]["document"]
    assert c.get(f"/api/bicycles/{bid}", headers=h).json()["head_version"] == 3
    txt = c.get(f"/api/bicycles/{bid}/revisions/2/benchmark.txt", headers=h).text
    assert "c = 0.07" in txt


def test_outdated_save_answers_409_with_current(env: Env) -> None:
    c, h = env.client, env.h("designer")
    bid = c.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=h).json()["id"]
    assert c.put(f"/api/bicycles/{bid}", json={"base_version": 1, "document": _doc(mB=80.0)}, headers=h).status_code == 200
    r = c.put(f"/api/bicycles/{bid}", json={"base_version": 1, "document": _doc(mB=90.0)}, headers=h)
    assert r.status_code == 409
    body = r.json()
    assert r.headers["content-type"].startswith("application/problem+json")
    assert body["field"] == "base_version"
    assert body["current"]["version"] == 2 and body["current"]["document"]["parameters"]["mB"] == 80.0
    assert [rev["document"]["parameters"]["mB"] for rev in c.get(f"/api/bicycles/{bid}/revisions", headers=h).json()] == [85.0, 80.0]


@pytest.mark.own_database  # two clients write at once
def test_two_concurrent_writers_one_409_no_update_lost(env: Env) -> None:
    """Two clients save on the same base version at the same moment, many times over."""
    h = env.h("designer")
    bid = env.client.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=h).json()["id"]
    app = env.client.app
    rounds = 12
    with TestClient(app) as a, TestClient(app) as b:
        for k in range(rounds):
            base = a.get(f"/api/bicycles/{bid}", headers=h).json()["head_version"]
            barrier = threading.Barrier(2)
            results: dict[str, object] = {}

            def write(name: str, client: TestClient, mass: float) -> None:
                barrier.wait()
                results[name] = client.put(f"/api/bicycles/{bid}", json={"base_version": base, "document": _doc(mB=mass)}, headers=h)

            ta = threading.Thread(target=write, args=("a", a, 60.0 + k))
            tb = threading.Thread(target=write, args=("b", b, 100.0 + k))
            for t in (ta, tb):
                t.start()
            for t in (ta, tb):
                t.join()
            codes = sorted(r.status_code for r in results.values())
            assert codes == [200, 409], [r.text for r in results.values()]
            winner = next(r for r in results.values() if r.status_code == 200).json()
            loser = next(r for r in results.values() if r.status_code == 409).json()
            assert loser["current"]["version"] == winner["version"] == base + 1
            assert loser["current"]["document"] == winner["document"]
    history = env.client.get(f"/api/bicycles/{bid}/revisions", headers=h).json()
    assert [rev["version"] for rev in history] == list(range(1, rounds + 2))


def test_design_revisions_conflict_and_restore(env: Env) -> None:
    c, h = env.client, env.h("designer")
    bid = c.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=h).json()["id"]
    body = {"name": "trail", "bicycle_id": bid, "changes": {"c": 0.07}, "dependent": ["IRyy", "IBxx", "IBxz", "IFyy", "zB"], "solve_at": 5.0}
    d = c.post("/api/designs", json=body, headers=h).json()
    assert d["current"]["status"] == "solved" and d["current"]["plant_revision"] == {"bicycle_id": bid, "version": 1}
    assert d["current"]["residual"] > 0  # solved at one speed: not matchable at every speed
    # the plant changes: a new design revision is tied to the new plant revision
    c.put(f"/api/bicycles/{bid}", json={"base_version": 1, "document": _doc(mB=80.0)}, headers=h)
    save = {k: v for k, v in body.items() if k not in ("name", "bicycle_id")}
    r2 = c.put(f"/api/designs/{d['id']}", json={"base_version": 1, **save}, headers=h).json()
    assert r2["version"] == 2 and r2["plant_revision"]["version"] == 2
    stale = c.put(f"/api/designs/{d['id']}", json={"base_version": 1, **save}, headers=h)
    assert stale.status_code == 409 and stale.json()["current"]["version"] == 2
    back = c.post(f"/api/designs/{d['id']}/restore", json={"version": 1, "base_version": 2}, headers=h).json()
    assert back["version"] == 3 and back["plant_revision"]["version"] == 1 and back["reference"] == d["current"]["reference"]


def test_device_edit_conflict_keeps_old_values(env: Env) -> None:
    c, h = env.client, env.h("designer")
    dev = c.post("/api/devices", json={"name": "sbw", "serial_url": "/dev/ttyACM0"}, headers=h).json()
    r = c.patch(f"/api/devices/{dev['id']}", json={"version": 1, "serial_url": "socket://127.0.0.1:7000"}, headers=h)
    assert r.status_code == 200 and r.json()["version"] == 2
    stale = c.patch(f"/api/devices/{dev['id']}", json={"version": 1, "serial_url": "loop://"}, headers=h)
    assert stale.status_code == 409 and stale.json()["current"]["serial_url"] == "socket://127.0.0.1:7000"
    from sqlalchemy import select

    from refbike.store.models import AuditEvent

    with env.sessions()() as db:
        events = list(db.scalars(select(AuditEvent).where(AuditEvent.entity == "device")))
    assert events[-1].detail["old"] == {"serial_url": "/dev/ttyACM0"}
