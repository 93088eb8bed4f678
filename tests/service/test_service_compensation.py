"""Issue 17 in the service: a diagnosis run's model as a stored object, checked against trials; its
compensated gain table stored with its block, judged by the gate under the diagnosed model and
pushed as table schema 2 (an old schema-1 firmware refuses it)."""

from __future__ import annotations

import copy
import pickle
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from device_bridge.simbike.firmware import SimulatedFirmware
from device_bridge.simbike.server import BikeServer
from refbike.service.demo_data import THESIS_PLANT
from refbike.service.gain_table_store import gain_table_hash
from refbike.service.jobs import run_one
from refbike.store.models import DiagnosisRun, Job
from svc_support import MOTOR_REPORT, Env, confirmed_push, succeeded_run, teensy_log

SHARED = Path(__file__).resolve().parents[3] / "shared" / "data" / "sbw-thesis-2024"
THESIS_MATCHING = {"changes": {"c": 0.0763}, "dependent": ["IRyy", "IBxx", "IBxz", "IFyy", "zB"], "solve_at": "each_speed"}


@pytest.fixture(scope="module", autouse=True)
def _one_compensation_design_per_module() -> Iterator[None]:
    """The compensate job's numerics, computed once per distinct input in this module.

    Every test here compensates the same diagnosed model of the same thesis design (on each
    database): what is tested is the service around it. The job still calls the real
    ``design_compensation`` (the first call computes it, about 4 s); later calls with equal inputs
    (the design's plant and gains, the diagnosed model, the options) get a copy of that result. tests/diagnosis/test_compensate.py tests the numerics.
    """
    from refbike.service.jobs import compensate as job

    real = job.design_compensation
    done: dict[bytes, Any] = {}

    def once(design: Any, dm: Any, **kwargs: Any) -> Any:
        F, G = design.gains(np.arange(0.5, 10.0, 0.25))
        key = pickle.dumps((repr(design.plant), F.tobytes(), G.tobytes(), repr(dm), sorted(kwargs.items())))
        if key not in done:
            done[key] = real(design, dm, **kwargs)
        return copy.deepcopy(done[key])

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(job, "design_compensation", once)
        yield


def _design(env: Env) -> int:
    h = env.h("designer")
    bike = env.client.post("/api/bicycles", json={"document": THESIS_PLANT}, headers=h).json()["id"]
    r = env.client.post("/api/designs", json={"name": "thesis", "bicycle_id": bike, **THESIS_MATCHING}, headers=h)
    assert r.status_code == 201, r.text
    return r.json()["id"]


def _trial(env: Env, seed: int = 0) -> int:
    r = env.client.post("/api/trials", files={"file": (f"t{seed}.log", teensy_log(seed))},
                        data={"kind": "impulse", "controller": "mm", "speed_mps": "3"}, headers=env.h("reviewer"))
    assert r.status_code == 201, r.text
    return r.json()["id"]


def _set_report(env: Env, run_id: int, report: dict[str, Any]) -> None:
    with env.sessions()() as db:
        db.get(Job, db.get(DiagnosisRun, run_id).job_id).result = report
        db.commit()


def _compensate(env: Env, run_id: int, name: str = "compensated") -> dict[str, Any]:
    r = env.client.post(f"/api/diagnosis-runs/{run_id}/compensations", json={"name": name}, headers=env.h("designer"))
    assert r.status_code == 202, r.text
    assert run_one(env.sessions()) == r.json()["id"]
    job = env.client.get(f"/api/jobs/{r.json()['id']}", headers=env.h("viewer")).json()
    assert job["status"] == "succeeded", job["error"]
    return job["result"]


# --- the diagnosed model -----------------------------------------------------------------------
def test_a_run_that_has_not_succeeded_has_no_model_yet(env: Env) -> None:
    design, trial = _design(env), _trial(env)
    run = env.client.post("/api/diagnosis-runs", json={"trial_ids": [trial], "design_id": design}, headers=env.h("reviewer")).json()
    for method, path, body, who in (("GET", "model", None, "viewer"), ("POST", "compensations", {"name": "x"}, "designer"),
                                    ("POST", "validations", {"trial_ids": [trial]}, "reviewer")):
        r = env.client.request(method, f"/api/diagnosis-runs/{run['id']}/{path}", json=body, headers=env.h(who))
        assert r.status_code == 409, (path, r.text)
        assert "has not succeeded" in r.json()["detail"] and "queued" in r.json()["detail"] and r.json()["field"] == "run_id"
    with env.sessions()() as db:
        db.get(Job, run["job"]["id"]).status = "failed"
        db.commit()
    r = env.client.get(f"/api/diagnosis-runs/{run['id']}/model", headers=env.h("viewer"))
    assert r.status_code == 409 and "failed" in r.json()["detail"]
    assert env.client.get("/api/diagnosis-runs/999999/model", headers=env.h("viewer")).status_code == 404


def test_the_model_of_a_succeeded_run_names_its_effects_design_plant_and_trials(env: Env) -> None:
    design, trials = _design(env), [_trial(env, 1), _trial(env, 2)]
    run = succeeded_run(env, trials, design)
    r = env.client.get(f"/api/diagnosis-runs/{run}/model", headers=env.h("viewer"))
    assert r.status_code == 200, r.text
    m = r.json()
    best = MOTOR_REPORT["ranking"][0]["effects"][0]
    assert m["effects"] == [{"effect": "motor_torque_gain", "parameters": best["parameters"], "ci95": best["ci95"], "scope": "all"}]
    assert m["design_revision"] == {"design_id": design, "version": 1}
    head = env.client.get(f"/api/designs/{design}", headers=env.h("viewer")).json()["current"]
    assert m["plant_revision"] == head["plant_revision"]
    assert m["trial_ids"] == trials and m["verdict"] == "explained" and m["fit"] == MOTOR_REPORT["fit"]


def test_no_significant_mismatch_is_the_nominal_model(env: Env) -> None:
    run = succeeded_run(env, [_trial(env)], _design(env), {**MOTOR_REPORT, "verdict": "no_significant_mismatch"})
    m = env.client.get(f"/api/diagnosis-runs/{run}/model", headers=env.h("viewer")).json()
    assert m["effects"] == [] and m["verdict"] == "no_significant_mismatch"


@pytest.mark.parametrize("body,field", [({"trial_ids": []}, "trial_ids"), ({"trial_ids": [0]}, "trial_ids.0"),
                                        ({"trial_ids": ["1"]}, "trial_ids.0"), ({"trial_ids": [1], "x": 1}, "x"),
                                        ({"trial_ids": [999999]}, "trial_ids.0")])
def test_validation_requests_are_checked(env: Env, body: dict, field: str) -> None:
    run = succeeded_run(env, [_trial(env)], _design(env))
    r = env.client.post(f"/api/diagnosis-runs/{run}/validations", json=body, headers=env.h("reviewer"))
    assert r.status_code == 422 and r.json()["field"] == field, r.text


@pytest.mark.skipif(not SHARED.exists(), reason="shared/data/sbw-thesis-2024 is not present")
def test_checking_the_model_against_trials_gives_nominal_and_best_fit(env: Env) -> None:
    names = ["eigen_mm_sil6.5n2_10.8kph.log", "eigen_mm_sil6.5n2_14.4kph.log"]
    ids = []
    for name in names:
        path = next(SHARED.glob(f"*/{name}"))
        ids.append(env.client.post("/api/trials", files={"file": (path.name, path.read_bytes())}, headers=env.h("reviewer")).json()["id"])
    run = succeeded_run(env, ids[:1], _design(env))
    r = env.client.post(f"/api/diagnosis-runs/{run}/validations", json={"trial_ids": ids}, headers=env.h("reviewer"))
    assert r.status_code == 202, r.text
    assert run_one(env.sessions()) == r.json()["id"]
    job = env.client.get(f"/api/jobs/{r.json()['id']}", headers=env.h("viewer")).json()
    assert job["status"] == "succeeded", job["error"]
    out = job["result"]
    assert out["run_id"] == run and out["trial_ids"] == ids and out["observations"]["weave"] >= 1
    assert set(out["fit"]) == {"nominal", "best"} and out["fit"]["nominal"].keys() == out["fit"]["best"].keys()
    # a motor at 0.85 of the command predicts other weaves than the nominal bike
    assert out["fit"]["nominal"] != out["fit"]["best"]
    assert out["model"] == [{"effect": "motor_torque_gain", "parameters": {"k": 0.85}}]
    listed = env.client.get(f"/api/diagnosis-runs/{run}/validations", headers=env.h("viewer")).json()
    assert [j["id"] for j in listed] == [job["id"]]
    # the database picks a run's jobs by the run id in their params: another run lists none of them
    other = succeeded_run(env, ids[:1], _design(env))
    assert env.client.get(f"/api/diagnosis-runs/{other}/validations", headers=env.h("viewer")).json() == []


# --- the compensated table ---------------------------------------------------------------------
def test_compensation_stores_a_table_tied_to_the_run_with_its_block(env: Env) -> None:
    design = _design(env)
    run = succeeded_run(env, [_trial(env)], design)
    out = _compensate(env, run)
    table = env.client.get(f"/api/gain-tables/{out['gain_table_id']}", headers=env.h("viewer")).json()
    assert table["diagnosis_run_id"] == run and table["design_revision"] == {"design_id": design, "version": 1}
    assert table["created_by"] == env.user_ids["designer"]  # the job stores it as the person who asked
    assert table["compensation"]["block"] == {"motor_torque_gain": 0.85} == out["compensation"]
    assert table["compensation"]["diagnosis_run_id"] == run
    # the hash covers the block: the same numbers without it are another table
    assert table["content_hash"] == gain_table_hash(table["speeds"], table["F_total"], table["G"], {"motor_torque_gain": 0.85})
    assert table["content_hash"] != gain_table_hash(table["speeds"], table["F_total"], table["G"])
    pred = table["compensation"]["predicted"]
    assert pred["speeds"] and len(pred["speeds"]) == len(pred["error_plain"]) == len(pred["error_compensated"])
    pairs = [(p, c) for p, c in zip(pred["error_plain"], pred["error_compensated"], strict=True) if p is not None]
    # the motor factor is inverted: the weave moves to the reference (at a speed where a re-designed
    # row was reverted for the gate's sake, it stays at least as close as the plain table's)
    assert pairs and all(c <= p for p, c in pairs) and sum(c < 0.2 * p for p, c in pairs) >= 0.8 * len(pairs)
    assert out["safety"]["passed"] is True
    assert any("diagnosed model" in c["name"] for c in out["safety"]["checks"])
    listed = env.client.get(f"/api/diagnosis-runs/{run}/gain-tables", headers=env.h("viewer")).json()
    assert [t["id"] for t in listed] == [table["id"]]
    doc = env.client.get(f"/api/gain-tables/{table['id']}/download/json", headers=env.h("viewer")).json()
    assert doc["compensation"] == {"motor_torque_gain": 0.85} and doc["content_hash"] == table["content_hash"]
    header = env.client.get(f"/api/gain-tables/{table['id']}/download/h", headers=env.h("viewer")).text
    # the block in the image's order: fork, gyro, speed slope, offset, motor, viscous, Coulomb tau, width
    assert "static const float refbike_compensation[8] = {1.0f, 1.0f, 1.0f, 0.0f, 0.85f, 0.0f, 0.0f, 0.05f};" in header
    again = _compensate(env, run, "the same again")  # the same table twice is the stored one
    assert again["gain_table_id"] == table["id"] and again["created"] is False


@pytest.mark.parametrize("body,field", [({"name": ""}, "name"), ({}, "name"), ({"name": "x" * 201}, "name"),
                                        ({"name": "ok", "speeds": [1]}, "speeds"), ({"name": 3}, "name")])
def test_compensation_requests_are_checked(env: Env, body: dict, field: str) -> None:
    run = succeeded_run(env, [_trial(env)], _design(env))
    r = env.client.post(f"/api/diagnosis-runs/{run}/compensations", json=body, headers=env.h("designer"))
    assert r.status_code == 422 and r.json()["field"] == field, r.text


def test_a_stored_block_out_of_bounds_is_refused_by_the_gate(env: Env) -> None:
    from refbike.store.models import StoredGainTable

    run = succeeded_run(env, [_trial(env)], _design(env))
    out = _compensate(env, run)
    with env.sessions()() as db:  # a record altered behind the service's back
        row = db.get(StoredGainTable, out["gain_table_id"])
        row.compensation = {**row.compensation, "block": {"motor_torque_gain": 9.0}}
        db.commit()
    device = env.client.post("/api/devices", json={"name": "sbw", "serial_url": "loop://"}, headers=env.h("designer")).json()
    r = env.client.post(f"/api/devices/{device['id']}/pushes", json={"gain_table_id": out["gain_table_id"], "confirm_device": "sbw",
                                                                    "confirm_table_hash": out["content_hash"][:12]},
                        headers=env.h("designer"))
    assert r.status_code == 422 and "motor_torque_gain" in r.json()["detail"], r.text


def test_the_gate_judges_a_compensated_table_under_the_diagnosed_model_and_its_edges(env: Env) -> None:
    run = succeeded_run(env, [_trial(env)], _design(env))
    out = _compensate(env, run)
    device = env.client.post("/api/devices", json={"name": "sbw", "serial_url": "loop://"}, headers=env.h("designer")).json()
    table = env.client.get(f"/api/gain-tables/{out['gain_table_id']}", headers=env.h("viewer")).json()
    ok = env.client.post(f"/api/devices/{device['id']}/pushes", json=confirmed_push(device, table), headers=env.h("designer"))
    assert ok.status_code == 202, ok.text
    names = [c["name"] for c in ok.json()["safety"]["checks"]]
    assert "stability under the diagnosed model" in names and sum("95 % interval" in n for n in names) == 2
    # the same table when the run's model says the motor gives only 0.3: unstable under it, refused
    weak = copy.deepcopy(MOTOR_REPORT)
    weak["ranking"][0]["effects"][0].update(parameters={"k": 0.3}, ci95={"k": [0.3, 0.32]})
    _set_report(env, run, weak)
    r = env.client.post(f"/api/devices/{device['id']}/pushes", json=confirmed_push(device, table), headers=env.h("designer"))
    assert r.status_code == 422 and r.json()["title"] == "Refused by the safety gate", r.text
    assert "stability under the diagnosed model: unstable" in r.json()["detail"]
    # the diagnosed model itself fine, the low end of its interval not: refused, naming the edge
    wide = copy.deepcopy(MOTOR_REPORT)
    wide["ranking"][0]["effects"][0]["ci95"] = {"k": [0.3, 0.9]}
    _set_report(env, run, wide)
    r = env.client.post(f"/api/devices/{device['id']}/pushes", json=confirmed_push(device, table), headers=env.h("designer"))
    assert r.status_code == 422 and "low end of its 95 % interval (0.3)" in r.json()["detail"], r.text
    assert "stability under the diagnosed model:" not in r.json()["detail"]
    pushes = env.client.get(f"/api/devices/{device['id']}/pushes", headers=env.h("viewer")).json()
    assert [p["outcome"] for p in pushes[:2]] == ["not_sent", "not_sent"] and r.json()["push_id"] == pushes[0]["id"]


def test_a_compensated_table_reaches_a_schema_2_bike_and_an_old_firmware_refuses_it(env: Env) -> None:
    run = succeeded_run(env, [_trial(env)], _design(env))
    out = _compensate(env, run)
    table = env.client.get(f"/api/gain-tables/{out['gain_table_id']}", headers=env.h("viewer")).json()
    new_fw, old_fw = SimulatedFirmware(None), SimulatedFirmware(None, schemas=(1,))
    with BikeServer(new_fw, "socket://127.0.0.1:0") as bike, BikeServer(old_fw, "socket://127.0.0.1:0") as old:
        outcomes = {}
        for name, url in (("new", bike.url), ("old", old.url)):
            device = env.client.post("/api/devices", json={"name": name, "serial_url": url}, headers=env.h("designer")).json()
            push = env.client.post(f"/api/devices/{device['id']}/pushes", json=confirmed_push(device, table), headers=env.h("designer"))
            assert push.status_code == 202, push.text
            assert run_one(env.sessions()) == push.json()["job_id"]
            outcomes[name] = env.client.get(f"/api/pushes/{push.json()['id']}", headers=env.h("viewer")).json()
    assert outcomes["new"]["outcome"] == "succeeded", outcomes["new"]["detail"]
    active = new_fw.store.active
    assert active is not None and active.table.compensation is not None
    assert float(active.table.compensation[4]) == pytest.approx(0.85, rel=1e-6)  # motor_torque_gain, float32 on the bike
    assert outcomes["old"]["outcome"] == "failed"
    assert "cannot run a compensation block" in outcomes["old"]["detail"], outcomes["old"]["detail"]


# --- which table was on the bike ---------------------------------------------------------------
def test_a_trial_is_tagged_with_its_table_and_a_recorded_trial_keeps_the_bridge_s_record(env: Env) -> None:
    from refbike.store.models import StoredTrial

    run = succeeded_run(env, [_trial(env)], _design(env))
    out = _compensate(env, run)
    uploaded, recorded = _trial(env, 5), _trial(env, 6)
    h = env.h("reviewer")
    assert env.client.get(f"/api/trials/{uploaded}/gain-table", headers=h).json()["source"] == "none"
    r = env.client.put(f"/api/trials/{uploaded}/gain-table", json={"gain_table_id": out["gain_table_id"], "comment": "after push"}, headers=h)
    assert r.status_code == 200, r.text
    assert r.json() | {"created_at": None} == {"trial_id": uploaded, "gain_table_id": out["gain_table_id"], "content_hash": out["content_hash"],
                                               "compensated": True, "source": "tagged", "comment": "after push", "created_at": None}
    back = env.client.put(f"/api/trials/{uploaded}/gain-table", json={"gain_table_id": None}, headers=h).json()  # the newest wins
    assert back["gain_table_id"] is None and back["compensated"] is False and back["source"] == "tagged"
    for body, field in (({"gain_table_id": 999999}, "gain_table_id"), ({"gain_table_id": "1"}, "gain_table_id"),
                        ({"gain_table_id": 1, "extra": 1}, "extra"), ({}, "gain_table_id"), ({"gain_table_id": None, "comment": "x" * 2001}, "comment")):
        bad = env.client.put(f"/api/trials/{uploaded}/gain-table", json=body, headers=h)
        assert bad.status_code == 422 and bad.json()["field"] == field, (body, bad.text)
    assert env.client.put(f"/api/trials/{uploaded}/gain-table", json={"gain_table_id": None}, headers=env.h("viewer")).status_code == 403
    with env.sessions()() as db:
        t = db.get(StoredTrial, recorded)
        t.meta = {**t.meta, "recording": {"gain_table_hash": out["content_hash"], "simulated": True}}
        db.commit()
    seen = env.client.get(f"/api/trials/{recorded}/gain-table", headers=h).json()
    assert seen["source"] == "recorded" and seen["gain_table_id"] == out["gain_table_id"] and seen["compensated"] is True
    r = env.client.put(f"/api/trials/{recorded}/gain-table", json={"gain_table_id": None}, headers=h)
    assert r.status_code == 409 and "recorded through the bridge" in r.json()["detail"]


@pytest.mark.skipif(not SHARED.exists(), reason="shared/data/sbw-thesis-2024 is not present")
def test_review_markers_name_the_table_each_trial_ran_with(env: Env) -> None:
    path = next(SHARED.glob("*/eigen_mm_sil6.5n2_10.8kph.log"))
    tid = env.client.post("/api/trials", files={"file": (path.name, path.read_bytes())}, headers=env.h("reviewer")).json()["id"]
    run = succeeded_run(env, [tid], _design(env))
    out = _compensate(env, run)
    before = env.client.get("/api/plots/review", params={"trial_ids": str(tid)}, headers=env.h("viewer")).json()
    assert before["weave"] and all(m["gain_table_id"] is None and m["compensated"] is False for m in before["weave"])
    env.client.put(f"/api/trials/{tid}/gain-table", json={"gain_table_id": out["gain_table_id"]}, headers=env.h("reviewer"))
    after = env.client.get("/api/plots/review", params={"trial_ids": str(tid)}, headers=env.h("viewer")).json()
    assert all(m["gain_table_id"] == out["gain_table_id"] and m["compensated"] is True for m in after["weave"])
