"""Resources end to end: eigenvalues against the published benchmark, designs, gain tables and
their downloads, trials kept verbatim, problems naming the field at fault, the OpenAPI document."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import re
from pathlib import Path

import pytest

from refbike.service.demo_data import THESIS_PLANT
from refbike.service.jobs import run_one
from svc_support import BENCHMARK_DOC, Env, confirmed_push, teensy_log

SHARED = Path(__file__).resolve().parents[3] / "shared" / "data" / "sbw-thesis-2024"


def _bike(env: Env) -> int:
    return env.client.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=env.h("designer")).json()["id"]


def test_benchmark_eigenvalues_match_the_published_values(env: Env) -> None:
    bid = _bike(env)
    r = env.client.get(f"/api/bicycles/{bid}/eigenvalues", params={"speeds": "0:10:101"}, headers=env.h("viewer"))
    assert r.status_code == 200
    doc = r.json()
    assert doc["weave_speed"] == pytest.approx(4.29238253634111, abs=1e-8)
    assert doc["capsize_speed"] == pytest.approx(6.02426201538837, abs=1e-8)
    key = lambda z: (round(z.real, 6), z.imag)  # noqa: E731
    at5 = sorted((complex(*z) for z in doc["eigenvalues"][doc["speeds"].index(5.0)]), key=key)
    expected = sorted([-14.0783896928, -0.7753418822 + 4.4648677138j, -0.7753418822 - 4.4648677138j, -0.3228664290 + 0j], key=key)
    assert max(abs(a - b) for a, b in zip(at5, expected)) < 1e-8
    assert doc["modes"]["weave"][50] == pytest.approx([-0.7753418822, 4.4648677138], abs=1e-8)


def test_design_is_solved_and_its_reference_has_eigenvalues(env: Env) -> None:
    from refbike.service.demo import thesis_plant_document

    c, h = env.client, env.h("designer")
    bid = c.post("/api/bicycles", json={"document": thesis_plant_document()}, headers=h).json()["id"]
    body = {"name": "thesis", "bicycle_id": bid, "changes": {"c": 0.0763}, "dependent": ["IRyy", "IBxx", "IBxz", "IFyy", "zB"]}
    d = c.post("/api/designs", json={**body, "solve_at": 5.0}, headers=h).json()["current"]
    assert d["dependent_values"]["IRyy"] == pytest.approx(0.2618, abs=1e-4)
    assert d["dependent_values"]["IBxz"] == pytest.approx(1.040, abs=1e-3)
    assert d["feasible"] is False and any("IFyy" in v for v in d["violations"])  # the thesis's infeasible reference
    eig = c.get(f"/api/designs/{d['design_id']}/eigenvalues", params={"speeds": "1:6:6"}, headers=h).json()
    assert len(eig["eigenvalues"]) == 6 and all(len(row) == 4 for row in eig["eigenvalues"])
    # no constant reference matches at all speeds with this set: stored as infeasible with suggestions
    bad = c.post("/api/designs", json={**body, "solve_at": "all_speeds"}, headers=h).json()["current"]
    assert bad["status"] == "infeasible" and bad["reference"] is None and bad["violations"]
    r = c.get(f"/api/designs/{bad['design_id']}/eigenvalues", headers=h)
    assert r.status_code == 422 and r.json()["field"] == "status"
    each = c.post("/api/designs", json={**body, "solve_at": "each_speed"}, headers=h).json()["current"]
    assert each["status"] == "solved" and each["residual"] < 1e-9
    assert c.get(f"/api/designs/{each['design_id']}/eigenvalues", params={"speeds": "1:5:5"}, headers=h).status_code == 200


def test_gain_table_storage_hash_and_downloads(env: Env) -> None:
    c, h = env.client, env.h("designer")
    body = {"name": "thesis gains", "speeds": [1.0, 2.5, 4.0], "F_total": [[1.5, -2, 0.25, 3e-5], [1, 2, 3, 4], [0, 0, 0, 1]],
            "G": [[0.5, 1.25], [0, 1], [1, 1]]}
    r = c.post("/api/gain-tables", json=body, headers=h)
    assert r.status_code == 201
    table = r.json()
    canon = json.dumps({"speeds": body["speeds"], "F_total": [[float(x) for x in row] for row in body["F_total"]],
                        "G": [[float(x) for x in row] for row in body["G"]]}, separators=(",", ":"))
    assert table["content_hash"] == hashlib.sha256(canon.encode()).hexdigest()
    again = c.post("/api/gain-tables", json=body, headers=h)
    assert again.status_code == 200 and again.json()["id"] == table["id"]  # immutable, content-addressed
    rows = list(csv.reader(io.StringIO(c.get(f"/api/gain-tables/{table['id']}/download/csv", headers=h).text)))
    assert rows[0] == ["speed_mps", "f1", "f2", "f3", "f4", "g1", "g2"]
    assert [float(x) for x in rows[1]] == [1.0, 1.5, -2.0, 0.25, 3e-5, 0.5, 1.25]
    js = c.get(f"/api/gain-tables/{table['id']}/download/json", headers=h).json()
    assert js["F_total"] == table["F_total"] and js["content_hash"] == table["content_hash"]
    header = c.get(f"/api/gain-tables/{table['id']}/download/h", headers=h).text
    assert "#define REFBIKE_GAIN_TABLE_ROWS 3" in header and table["content_hash"] in header
    array = header[header.index("[7] = {") + 7:header.index("};")]
    numbers = [float(x.rstrip("f")) for x in re.findall(r"-?\d+(?:\.\d*)?(?:e[-+]?\d+)?f", array)]
    assert numbers == pytest.approx([1.0, 1.5, -2, 0.25, 3e-5, 0.5, 1.25, 2.5, 1, 2, 3, 4, 0, 1, 4.0, 0, 0, 0, 1, 1, 1], rel=1e-8)


@pytest.mark.parametrize("change,field", [
    ({"F_total": [[1, 2, 3], [1, 2, 3, 4]]}, "F_total.0"),
    ({"G": [[1, 2]]}, "G"),
    ({"speeds": [2.0, 1.0]}, "speeds"),
])
def test_gain_table_problems_name_the_field(env: Env, change, field) -> None:
    body = {"name": "t", "speeds": [1.0, 2.0], "F_total": [[1, 2, 3, 4], [1, 2, 3, 4]], "G": [[1, 0], [1, 0]], **change}
    r = env.client.post("/api/gain-tables", json=body, headers=env.h("designer"))
    assert r.status_code == 422 and r.headers["content-type"].startswith("application/problem+json")
    assert r.json()["field"] == field


def test_parameter_and_validation_problems_name_the_field(env: Env) -> None:
    c, h = env.client, env.h("designer")
    bad = json.loads(json.dumps(BENCHMARK_DOC))
    bad["parameters"]["lam"] = 18.0  # degrees given for radians
    r = c.post("/api/bicycles", json={"document": bad}, headers=h)
    assert r.status_code == 422 and r.json()["field"] == "lam"
    del bad["parameters"]["lam"]
    assert c.post("/api/bicycles", json={"document": bad}, headers=h).json()["field"] == "lam"
    r = c.post("/api/bicycles", json={"document": {"parameters": "x"}}, headers=h)
    assert r.status_code == 422 and r.json()["field"] == "document.parameters"
    r = c.get(f"/api/bicycles/{_bike(env)}/eigenvalues", params={"speeds": "5:1:3"}, headers=h)
    assert r.status_code == 422 and r.json()["field"] == "speeds"
    r = c.get("/api/bicycles/999", headers=h)
    assert r.status_code == 404 and r.json()["field"] == "bicycle_id"


def test_a_parameter_set_is_checked_while_edited(env: Env) -> None:
    c, h = env.client, env.h("viewer")
    doc = json.loads(json.dumps(BENCHMARK_DOC))
    ok = c.post("/api/bicycles/check", json={"document": doc}, headers=h).json()
    assert ok["feasible"] is True and ok["warnings"] == [] and "mass_positive.rear_frame" in ok["checked"]
    doc["parameters"]["mB"] = -3.0  # within the bounds a parse checks, impossible all the same
    doc["parameters"]["IRyy"] = 0.5  # more than 2 IRxx: a suspicious wheel
    bad = c.post("/api/bicycles/check", json={"document": doc}, headers=h).json()
    by = {w["constraint"]: w for w in bad["warnings"]}
    assert by["mass_positive.rear_frame"]["impossible"] is True and by["mass_positive.rear_frame"]["parameters"] == ["mB"]
    assert by["triangle.rear_wheel"]["impossible"] is False and set(by["triangle.rear_wheel"]["parameters"]) == {"IRyy", "IRxx"}
    doc["parameters"]["lam"] = 18.0  # refused outright, naming the field
    r = c.post("/api/bicycles/check", json={"document": doc}, headers=h)
    assert r.status_code == 422 and r.json()["field"] == "lam"


def test_trial_bytes_kept_verbatim(env: Env) -> None:
    c, h = env.client, env.h("reviewer")
    real = SHARED / "impulse" / "eigen_mm_sil6.5n2_10.8kph.log"
    name, content = (real.name, real.read_bytes()) if real.exists() else ("eigen_mm_sil6.5n2_10.8kph.log", teensy_log(7))
    r = c.post("/api/trials", files={"file": (name, content)}, headers=h)
    assert r.status_code == 201, r.text
    t = r.json()
    assert t["sha256"] == hashlib.sha256(content).hexdigest() and t["size"] == len(content)
    assert (t["kind"], t["controller"], t["speed_mps"]) == ("impulse", "mm", pytest.approx(3.0))  # from the file name
    assert t["meta"]["rows"] > 0 and "lean_rate" in t["meta"]["columns"]
    got = c.get(f"/api/trials/{t['id']}/content", headers=h)
    assert got.content == content and got.headers["x-content-sha256"] == t["sha256"]
    dup = c.post("/api/trials", files={"file": ("copy.log", content)}, headers=h)
    assert dup.status_code == 409 and dup.json()["field"] == "file"
    broken = content.split(b"\n")
    broken[5] = b"1,2,three"
    r = c.post("/api/trials", files={"file": ("broken.log", b"\n".join(broken))}, headers=h)
    assert r.status_code == 422 and r.json()["field"].startswith("file:line")
    c.post(f"/api/trials/{t['id']}/reviews", json={"status": "needs_work", "comment": "window?"}, headers=h)
    c.post(f"/api/trials/{t['id']}/reviews", json={"status": "accepted"}, headers=h)
    reviews = c.get(f"/api/trials/{t['id']}/reviews", headers=h).json()
    assert [rv["status"] for rv in reviews] == ["needs_work", "accepted"]  # the history stays
    assert c.get(f"/api/trials/{t['id']}", headers=h).json()["review_status"] == "accepted"


def test_push_records_who_when_which_and_outcome(env: Env) -> None:
    c, h = env.client, env.h("designer")
    table = _design_table(env)
    dev = c.post("/api/devices", json={"name": "sbw", "serial_url": "loop://"}, headers=h).json()
    push = c.post(f"/api/devices/{dev['id']}/pushes", json=confirmed_push(dev, table), headers=h).json()
    assert push["outcome"] == "pending" and push["user_id"] == env.user_ids["designer"] and push["job_id"]
    assert run_one(env.sessions()) == push["job_id"]
    done = c.get(f"/api/pushes/{push['id']}", headers=h).json()
    assert done["outcome"] in ("not_sent", "succeeded", "failed") and done["finished_at"] and done["detail"]
    assert c.get(f"/api/devices/{dev['id']}/pushes", headers=h).json()[0]["id"] == push["id"]


def test_openapi_documents_every_route_and_the_problem_schema(env: Env) -> None:
    schema = env.client.get("/openapi.json", headers=env.h("viewer")).json()
    assert "ProblemModel" in schema["components"]["schemas"]
    assert len(schema["paths"]) >= 40
    put = schema["paths"]["/api/bicycles/{bicycle_id}"]["put"]
    assert "409" in put["responses"] and "403" in put["responses"]


def test_push_to_the_simulated_bike_activates_the_table(env: Env) -> None:
    from device_bridge.simbike.testing import running_simbike

    with running_simbike() as url:
        c, h = env.client, env.h("designer")
        table = _design_table(env)
        dev = c.post("/api/devices", json={"name": "simbike", "serial_url": url}, headers=h).json()
        push = c.post(f"/api/devices/{dev['id']}/pushes", json=confirmed_push(dev, table), headers=h).json()
        run_one(env.sessions())
        done = c.get(f"/api/pushes/{push['id']}", headers=h).json()
        assert done["outcome"] == "succeeded", done
        job = c.get(f"/api/jobs/{done['job_id']}", headers=h).json()
        assert job["result"]["result"]["outcome"] == "activated" and job["result"]["result"]["who"] == "designer"
        # a push that passed shows the gate's report (every check, its value and limit) and the table's one hash
        for shown in (push, done, c.get("/api/pushes", headers=h).json()[0]):
            assert shown["table_hash"] == table["content_hash"]
            assert shown["safety"]["passed"] is True
            assert {k["name"] for k in shown["safety"]["checks"]} >= {"stability", "gain_limits", "perturbation_torque"}
            assert all({"name", "message", "passed"} <= set(k) for k in shown["safety"]["checks"])
            assert any(k.get("value") is not None and k.get("limit") is not None for k in shown["safety"]["checks"])
        assert table["content_hash"][:12] in done["detail"]
        assert job["result"]["table_hash"] == table["content_hash"] and "table_hash" not in job["result"]["result"]


def _design_table(env: Env) -> dict:
    """A gain table computed from a stored design (the only kind the safety gate lets through)."""
    c, h = env.client, env.h("designer")
    # the thesis bicycle: its SIL-stabilised loops are stable at the table's speeds, so the gate can judge it
    bike = c.post("/api/bicycles", json={"document": THESIS_PLANT}, headers=h).json()
    design = c.post("/api/designs", json={"name": "trail", "bicycle_id": bike["id"], "changes": {"c": 0.0763},
                                         "dependent": ["IRyy", "IBxx", "IBxz", "IFyy", "zB"], "solve_at": "each_speed"},
                    headers=h).json()
    r = c.post("/api/gain-tables/from-design", json={"name": "from design", "design_id": design["id"]}, headers=h)
    assert r.status_code == 201, r.text
    return r.json()


def test_push_needs_confirmation_naming_device_and_table(env: Env) -> None:
    c, h = env.client, env.h("designer")
    table = _design_table(env)
    dev = c.post("/api/devices", json={"name": "sbw2", "serial_url": "loop://"}, headers=h).json()
    url = f"/api/devices/{dev['id']}/pushes"
    r = c.post(url, json={"gain_table_id": table["id"]}, headers=h)
    assert r.status_code == 422 and r.json()["field"] == "confirm_device"
    r = c.post(url, json={**confirmed_push(dev, table), "confirm_table_hash": "0" * 12}, headers=h)
    assert r.status_code == 422 and r.json()["field"] == "confirm_table_hash"
    assert c.get(url, headers=h).json() == []  # nothing was sent


def test_safety_gate_refuses_and_logs_an_unsafe_table(env: Env) -> None:
    c, h = env.client, env.h("designer")
    good = _design_table(env)
    F = [[f1, f2, f3 - 40.0, f4] for f1, f2, f3, f4 in good["F_total"]]  # positive lean-rate feedback
    bad = c.post("/api/gain-tables", json={"name": "bad", "speeds": good["speeds"], "F_total": F, "G": good["G"],
                                           "design_id": good["design_revision"]["design_id"]}, headers=h).json()
    dev = c.post("/api/devices", json={"name": "sbw3", "serial_url": "loop://"}, headers=h).json()
    r = c.post(f"/api/devices/{dev['id']}/pushes", json=confirmed_push(dev, bad), headers=h)
    assert r.status_code == 422, r.text
    problem = r.json()
    assert problem["title"] == "Refused by the safety gate" and problem["field"] == "gain_table_id"
    logged = c.get(f"/api/devices/{dev['id']}/pushes", headers=h).json()
    assert [p["outcome"] for p in logged] == ["not_sent"] and "safety gate" in logged[0]["detail"]
    # a table stored without its design cannot be checked, so it is not sent either
    loose = c.post("/api/gain-tables", json={"name": "loose", "speeds": [1.0, 2.0], "F_total": [[0, 0, 1, 0]] * 2,
                                             "G": [[0, 1]] * 2}, headers=h).json()
    r = c.post(f"/api/devices/{dev['id']}/pushes", json=confirmed_push(dev, loose), headers=h)
    assert r.status_code == 422 and "design" in r.json()["detail"]
