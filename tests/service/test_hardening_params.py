"""Issue 14 item 9: a bicycle is physically valid when saved (field named), unusual values are
warnings beside the field, and numbers are numbers in every request body."""

from __future__ import annotations

import copy
import json

import pytest
from sqlalchemy import func, select

from refbike.store.models import BicycleRevision
from svc_support import BENCHMARK_DOC, Env


def _doc(**changes) -> dict:
    doc = copy.deepcopy(BENCHMARK_DOC)
    for key, value in changes.items():
        if key == "uncertainty":
            doc["uncertainty"] = value
        else:
            doc["parameters"][key] = value
    return doc


def _revisions(env: Env) -> int:
    with env.sessions()() as db:
        return db.scalar(select(func.count()).select_from(BicycleRevision))


REFUSED = [
    ({"mB": -85}, "parameters.mB"), ({"mR": 0}, "parameters.mR"), ({"mF": -0.1}, "parameters.mF"),
    ({"IBxz": 100}, "parameters.IBxz"), ({"IHxz": 0.5}, "parameters.IHxz"), ({"IBxx": -9.2}, "parameters.IBxx"),
    ({"IRyy": 0}, "parameters.IRyy"), ({"mB": "85"}, "parameters.mB"), ({"mB": True}, "parameters.mB"),
    ({"mB": None}, "parameters.mB"), ({"uncertainty": {"mB": "1e308%"}}, "uncertainty.mB"),
    ({"uncertainty": {"mB": "5"}}, "uncertainty.mB"), ({"uncertainty": {"mB": ["1", 2]}}, "uncertainty.mB.0"),
]


@pytest.mark.parametrize("changes, field", REFUSED)
def test_impossible_bicycles_refused_on_save(env: Env, changes: dict, field: str) -> None:
    c, h = env.client, env.h("designer")
    r = c.post("/api/bicycles", json={"document": _doc(**changes)}, headers=h)
    assert r.status_code == 422 and r.json()["field"] == field, r.text
    bike = c.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=h).json()
    r = c.put(f"/api/bicycles/{bike['id']}", json={"base_version": 1, "document": _doc(**changes)}, headers=h)
    assert r.status_code == 422 and r.json()["field"] == field, r.text
    assert _revisions(env) == 1


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_json_numbers_refused(env: Env, literal: str) -> None:
    c, h = env.client, {**env.h("designer"), "Content-Type": "application/json"}
    text = json.dumps({"document": BENCHMARK_DOC}).replace('"mB": 85.0', f'"mB": {literal}')
    r = c.post("/api/bicycles", content=text, headers=h)
    assert r.status_code == 422 and "mB" in r.json()["field"], r.text
    text = json.dumps({"document": {**BENCHMARK_DOC, "uncertainty": {"mB": 1.0}}}).replace('"mB": 1.0', f'"mB": {literal}')
    r = c.post("/api/bicycles", content=text, headers=h)
    assert r.status_code == 422 and r.json()["field"].startswith("uncertainty.mB"), r.text
    assert _revisions(env) == 0


def test_unusual_values_are_warnings_not_refusals(env: Env) -> None:
    c, h = env.client, env.h("designer")
    r = c.post("/api/bicycles", json={"document": _doc(c=0.5, lam=0.9)}, headers=h)
    assert r.status_code == 201, r.text
    fields = {w["field"] for w in r.json()["warnings"]}
    assert {"parameters.c", "parameters.lam"} <= fields
    plain = c.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=h).json()
    assert plain["warnings"] == []
    r = c.put(f"/api/bicycles/{plain['id']}", json={"base_version": 1, "document": _doc(IRyy=0.2)}, headers=h)
    assert r.status_code == 200 and [w["field"] for w in r.json()["warnings"]] == ["parameters.IRyy"]


@pytest.mark.parametrize("body", [
    {"name": "d", "bicycle_id": 1, "changes": {"c": "0.07"}, "dependent": ["IRyy"], "solve_at": 5.0},
    {"name": "d", "bicycle_id": "1", "changes": {"c": 0.07}, "dependent": ["IRyy"], "solve_at": 5.0},
    {"name": "d", "bicycle_id": 1, "changes": {"c": 0.07}, "dependent": ["IRyy"], "solve_at": "5"},
])
def test_numbers_as_numbers_in_every_body(env: Env, body: dict) -> None:
    env.client.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=env.h("designer"))
    r = env.client.post("/api/designs", json=body, headers=env.h("designer"))
    assert r.status_code == 422, r.text


def test_non_finite_numbers_refused_in_every_body(env: Env) -> None:
    text = '{"name": "t", "speeds": [1.0, NaN], "F_total": [[1,2,3,4],[1,2,3,4]], "G": [[1,2],[1,2]]}'
    r = env.client.post("/api/gain-tables", content=text, headers={**env.h("designer"), "Content-Type": "application/json"})
    assert r.status_code == 422 and r.json()["field"].startswith("speeds"), r.text
