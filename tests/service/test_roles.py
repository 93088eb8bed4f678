"""Every route, every role: who may (2xx) and who may not (403; 401 without credentials).

The route table below must list exactly the routes the app has, so a new route without a role
test fails ``test_every_route_is_in_the_table``.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import Any

import pytest

from svc_support import BENCHMARK_DOC, PASSWORDS, Env, teensy_log

ROLES = ("admin", "designer", "reviewer", "viewer")
ALL = set(ROLES)
DESIGN = {"admin", "designer"}
TRIALS = {"admin", "reviewer"}
ADMIN = {"admin"}
_counter = itertools.count()


Req = Callable[[Env, dict[str, Any], str], dict[str, Any]]


def _head(env: Env, path: str) -> int:
    return env.client.get(path, headers=env.h("admin")).json()["head_version"]


def _fresh_job(env: Env, w: dict[str, Any], role: str) -> int:
    maker = role if role in DESIGN else "designer"
    r = env.client.post("/api/jobs", json={"kind": "sensitivity", "params": {"bicycle_id": w["bike"], "speeds": [4.0]}},
                        headers=env.h(maker))
    return r.json()["id"]


RECORD = {"admin", "designer", "reviewer"}
_RECORDING = {"kind": "impulse", "controller": "sil", "speed_mps": 4.0, "duration_s": 2.0}


def _fresh_recording(env: Env, w: dict[str, Any], role: str) -> int:
    maker = role if role in RECORD else "designer"
    return env.client.post(f"/api/devices/{w['device']}/recordings", json=_RECORDING, headers=env.h(maker)).json()["id"]


def _fresh_trial(env: Env, archived: bool) -> int:
    """A trial of its own for each role's archive (or restore) call: each call changes the trial's state."""
    r = env.client.post("/api/trials", files={"file": ("x.log", teensy_log(next(_counter) + 1))}, headers=env.h("admin"))
    trial = r.json()["id"]
    if archived:
        env.client.post(f"/api/trials/{trial}/archive", json={"reason": "setup"}, headers=env.h("admin"))
    return trial


def _own_token(env: Env, w: dict[str, Any], role: str) -> int:
    return env.client.post("/api/auth/tokens", json={"name": "x"}, headers=env.h(role)).json()["id"]


# (method, path template, who may, request builder -> kwargs for the client, path filled from the world)
ROUTES: list[tuple[str, str, set[str], Req | None]] = [
    ("POST", "/api/auth/logout", ALL, None),
    ("GET", "/api/auth/me", ALL, None),
    ("POST", "/api/auth/password", ALL, lambda e, w, r: {"json": {"current_password": PASSWORDS[r], "new_password": PASSWORDS[r]}}),
    ("POST", "/api/auth/tokens", ALL, lambda e, w, r: {"json": {"name": "script"}}),
    ("GET", "/api/auth/tokens", ALL, None),
    ("DELETE", "/api/auth/tokens/{token_id}", ALL, lambda e, w, r: {"path": {"token_id": _own_token(e, w, r)}}),
    ("GET", "/api/users", ADMIN, None),
    ("POST", "/api/users", ADMIN, lambda e, w, r: {"json": {"username": f"u{next(_counter)}", "password": "long-enough-pw", "role": "viewer"}}),
    ("GET", "/api/users/{user_id}", ADMIN, lambda e, w, r: {"path": {"user_id": e.user_ids["viewer"]}}),
    ("PATCH", "/api/users/{user_id}", ADMIN, lambda e, w, r: {"path": {"user_id": e.user_ids["viewer"]}, "json": {"active": True}}),
    ("GET", "/api/bicycles", ALL, None),
    ("POST", "/api/bicycles", DESIGN, lambda e, w, r: {"json": {"document": BENCHMARK_DOC}}),
    ("POST", "/api/bicycles/check", ALL, lambda e, w, r: {"json": {"document": BENCHMARK_DOC}}),
    ("GET", "/api/bicycles/{bicycle_id}", ALL, None),
    ("PUT", "/api/bicycles/{bicycle_id}", DESIGN, lambda e, w, r: {"json": {"base_version": _head(e, f"/api/bicycles/{w['bike']}"), "document": BENCHMARK_DOC}}),
    ("GET", "/api/bicycles/{bicycle_id}/revisions", ALL, None),
    ("GET", "/api/bicycles/{bicycle_id}/revisions/{version}", ALL, None),
    ("GET", "/api/bicycles/{bicycle_id}/revisions/{version}/benchmark.txt", ALL, None),
    ("GET", "/api/bicycles/{bicycle_id}/diff", ALL, lambda e, w, r: {"params": {"from": 1}}),
    ("POST", "/api/bicycles/{bicycle_id}/restore", DESIGN, lambda e, w, r: {"json": {"version": 1, "base_version": _head(e, f"/api/bicycles/{w['bike']}")}}),
    ("GET", "/api/bicycles/{bicycle_id}/eigenvalues", ALL, lambda e, w, r: {"params": {"speeds": "1:5:5"}}),
    ("GET", "/api/designs", ALL, None),
    ("POST", "/api/designs", DESIGN, lambda e, w, r: {"json": {"name": "n", "bicycle_id": w["bike"], "changes": {"c": 0.07},
                                                               "dependent": ["IRyy", "IBxx", "IBxz", "IFyy", "zB"], "solve_at": 4.0}}),
    ("GET", "/api/designs/{design_id}", ALL, None),
    ("PUT", "/api/designs/{design_id}", DESIGN, lambda e, w, r: {"json": {"base_version": _head(e, f"/api/designs/{w['design']}"), "changes": {"c": 0.075},
                                                                          "dependent": ["IRyy", "IBxx", "IBxz", "IFyy", "zB"], "solve_at": 5.0}}),
    ("GET", "/api/designs/{design_id}/revisions", ALL, None),
    ("GET", "/api/designs/{design_id}/revisions/{version}", ALL, None),
    ("POST", "/api/designs/{design_id}/restore", DESIGN, lambda e, w, r: {"json": {"version": 1, "base_version": _head(e, f"/api/designs/{w['design']}")}}),
    ("GET", "/api/designs/{design_id}/eigenvalues", ALL, lambda e, w, r: {"params": {"speeds": "1:5:5"}}),
    ("GET", "/api/gain-tables", ALL, None),
    ("POST", "/api/gain-tables", DESIGN, lambda e, w, r: {"json": {"name": "t", "speeds": [1.0, float(2 + next(_counter))],
                                                                   "F_total": [[1, 2, 3, 4], [1, 2, 3, 4]], "G": [[1, 0], [1, 0]]}}),
    ("POST", "/api/gain-tables/from-design", DESIGN, lambda e, w, r: {"json": {"name": "fd", "design_id": w["design"]}}),
    ("GET", "/api/gain-tables/{table_id}", ALL, None),
    ("GET", "/api/gain-tables/{table_id}/download/{fmt}", ALL, lambda e, w, r: {"path": {"fmt": "h"}}),
    ("GET", "/api/devices", ALL, None),
    ("POST", "/api/devices", DESIGN, lambda e, w, r: {"json": {"name": f"dev{next(_counter)}", "serial_url": "loop://"}}),
    ("GET", "/api/devices/{device_id}", ALL, None),
    ("PATCH", "/api/devices/{device_id}", DESIGN, lambda e, w, r: {"json": {"version": e.client.get(f"/api/devices/{w['device']}", headers=e.h("admin")).json()["version"], "notes": r}}),
    ("POST", "/api/devices/{device_id}/pushes", DESIGN, lambda e, w, r: {"json": {
        "gain_table_id": w["design_table"], "confirm_device": w["device_name"], "confirm_table_hash": w["design_table_hash"]}}),
    ("GET", "/api/devices/{device_id}/pushes", ALL, None),
    ("GET", "/api/devices/{device_id}/reachability", ALL, None),
    ("GET", "/api/pushes", ALL, None),
    ("GET", "/api/pushes/{push_id}", ALL, None),
    ("POST", "/api/devices/{device_id}/recordings", RECORD, lambda e, w, r: {"json": _RECORDING}),
    # the creator of a recording or an admin: a fresh one per role (the viewer's is the designer's)
    ("POST", "/api/recordings/{job_id}/stop", RECORD, lambda e, w, r: {"path": {"job_id": _fresh_recording(e, w, r)}}),
    ("GET", "/api/trials", ALL, None),
    ("POST", "/api/trials", TRIALS, lambda e, w, r: {"files": {"file": ("x.log", teensy_log(next(_counter) + 1))}}),
    ("GET", "/api/trials/{trial_id}", ALL, None),
    ("PATCH", "/api/trials/{trial_id}", TRIALS, lambda e, w, r: {"json": {"notes": r}}),
    ("POST", "/api/trials/{trial_id}/archive", TRIALS, lambda e, w, r: {"json": {"reason": r}, "path": {"trial_id": _fresh_trial(e, False)}}),
    ("POST", "/api/trials/{trial_id}/restore", TRIALS, lambda e, w, r: {"json": {"reason": r}, "path": {"trial_id": _fresh_trial(e, True)}}),
    ("GET", "/api/trials/{trial_id}/history", ALL, None),
    ("GET", "/api/trials/{trial_id}/content", ALL, None),
    ("POST", "/api/trials/{trial_id}/reviews", TRIALS, lambda e, w, r: {"json": {"status": "accepted", "comment": r}}),
    ("GET", "/api/trials/{trial_id}/reviews", ALL, None),
    ("POST", "/api/trials/{trial_id}/analyses", TRIALS, lambda e, w, r: {"json": {}}),
    ("GET", "/api/trials/{trial_id}/analyses", ALL, None),
    ("GET", "/api/analyses/{analysis_id}", ALL, None),
    ("GET", "/api/trials/{trial_id}/windows", ALL, None),
    ("GET", "/api/trials/{trial_id}/gain-table", ALL, None),
    ("PUT", "/api/trials/{trial_id}/gain-table", TRIALS, lambda e, w, r: {"json": {"gain_table_id": w["table"], "comment": r}}),
    ("PUT", "/api/trials/{trial_id}/windows", TRIALS, lambda e, w, r: {"json": {"windows": [[20, 220]], "comment": r}}),
    ("GET", "/api/jobs", ALL, None),
    ("POST", "/api/jobs", DESIGN, lambda e, w, r: {"json": {"kind": "sensitivity", "params": {"bicycle_id": w["bike"]}}}),
    ("GET", "/api/jobs/{job_id}", ALL, None),
    # the creator of a job or an admin: jobs here are made by the designer (or by the admin itself)
    ("POST", "/api/jobs/{job_id}/cancel", DESIGN, lambda e, w, r: {"path": {"job_id": _fresh_job(e, w, r)}}),
    ("POST", "/api/diagnosis-runs", TRIALS, lambda e, w, r: {"json": {"trial_ids": [w["trial"]], "design_id": w["design"]}}),
    ("GET", "/api/diagnosis-runs", ALL, None),
    ("GET", "/api/diagnosis-runs/{run_id}", ALL, None),
    ("GET", "/api/diagnosis-runs/{run_id}/model", ALL, lambda e, w, r: {"path": {"run_id": w["done_run"]}}),
    ("POST", "/api/diagnosis-runs/{run_id}/validations", TRIALS,
     lambda e, w, r: {"path": {"run_id": w["done_run"]}, "json": {"trial_ids": [w["trial"]]}}),
    ("GET", "/api/diagnosis-runs/{run_id}/validations", ALL, lambda e, w, r: {"path": {"run_id": w["done_run"]}}),
    ("POST", "/api/diagnosis-runs/{run_id}/compensations", DESIGN,
     lambda e, w, r: {"path": {"run_id": w["done_run"]}, "json": {"name": f"comp {r}"}}),
    ("GET", "/api/diagnosis-runs/{run_id}/compensations", ALL, lambda e, w, r: {"path": {"run_id": w["done_run"]}}),
    ("GET", "/api/diagnosis-runs/{run_id}/gain-tables", ALL, lambda e, w, r: {"path": {"run_id": w["done_run"]}}),
    # plot data for the browser UI (read-only computations)
    ("POST", "/api/plots/design-preview", ALL, lambda e, w, r: {"json": {"bicycle_id": w["bike"], "changes": {"c": 0.07},
                                                                          "dependent": ["IRyy", "IBxx", "IBxz", "IFyy", "zB"],
                                                                          "solve_at": 5.0, "speeds": "1:5:5", "suggest": False}}),
    ("GET", "/api/plots/designs/{design_id}/theory", ALL, lambda e, w, r: {"params": {"speeds": "1:5:5", "frequencies": "1:2:3"}}),
    ("GET", "/api/plots/designs/{design_id}/gains", ALL, None),
    ("GET", "/api/plots/trials/{trial_id}/series", ALL, None),
    ("GET", "/api/plots/review", ALL, None),
]
PUBLIC = {("GET", "/api/health"), ("POST", "/api/auth/login")}


def _path(template: str, w: dict[str, Any], extra: dict[str, Any]) -> str:
    values = {"bicycle_id": w["bike"], "design_id": w["design"], "table_id": w["table"], "device_id": w["device"],
              "trial_id": w["trial"], "push_id": w["push"], "analysis_id": w["analysis"], "run_id": w["run"],
              "job_id": w["job"], "version": 1, "fmt": "csv", **extra}
    return template.format(**values)


def test_every_route_is_in_the_table(env: Env) -> None:
    paths = env.client.get("/openapi.json", headers=env.h("viewer")).json()["paths"]
    app_routes = {(m.upper(), p) for p, ops in paths.items() for m in ops}
    table = {(m, p) for m, p, _, _ in ROUTES} | PUBLIC
    assert app_routes == table


@pytest.mark.parametrize("method,template,allowed,builder", ROUTES, ids=[f"{m} {p}" for m, p, _, _ in ROUTES])
def test_route_roles(env: Env, world: dict[str, Any], method: str, template: str, allowed: set[str],
                     builder: Req | None) -> None:
    w = world
    for who in (None, *ROLES):
        kwargs = builder(env, w, who or "viewer") if builder else {}
        path = _path(template, w, kwargs.pop("path", {}))
        r = env.client.request(method, path, headers=env.h(who), **kwargs)
        if who is None:
            assert r.status_code == 401, (path, r.text)
            assert r.headers["content-type"].startswith("application/problem+json")
        elif who in allowed:
            assert 200 <= r.status_code < 300, (who, method, path, r.status_code, r.text)
        else:
            assert r.status_code == 403, (who, method, path, r.status_code, r.text)
            assert r.json()["status"] == 403


def test_public_routes(env: Env) -> None:
    assert env.client.get("/api/health").json() == {"status": "ok"}
    r = env.client.post("/api/auth/login", json={"username": "viewer", "password": PASSWORDS["viewer"]})
    assert r.status_code == 200 and r.json()["user"]["role"] == "viewer"


def test_cancel_by_non_creator_is_refused(env: Env, world: dict[str, Any]) -> None:
    w = world  # w["job"] was made by the admin
    job = _fresh_job(env, w, "designer")
    other = env.client.post("/api/jobs", json={"kind": "sensitivity", "params": {"bicycle_id": w["bike"]}}, headers=env.h("admin")).json()["id"]
    assert env.client.post(f"/api/jobs/{other}/cancel", headers=env.h("designer")).status_code == 403
    assert env.client.post(f"/api/jobs/{job}/cancel", headers=env.h("designer")).json()["status"] == "cancelled"
