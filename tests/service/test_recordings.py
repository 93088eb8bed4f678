"""Recording a trial from the simulated bike through the ``record`` job, and the stop route."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import pytest

from device_bridge.simbike.testing import running_simbike
from refbike.service.jobs import run_one
from svc_support import Env


# One bike process per module (its start is most of a short test's time): each test registers a
# device of its own and every recording sets the speed and controller it needs; no test here
# pushes a table, so "no table on the bike" holds for all of them.
@pytest.fixture(scope="module")
def simbike() -> Iterator[str]:
    """The simulated bike on a free port (unpaced); stopped after the module."""
    with running_simbike() as url:
        yield url


@pytest.fixture(scope="module")
def csv_simbike() -> Iterator[str]:
    """The simulated bike emulating the existing firmware (plain CSV stream, pushes every 4 s)."""
    with running_simbike("--csv", "--impulse-every", "4", "--impulse-amplitude", "40") as url:
        yield url


def _device(env: Env, url: str) -> int:
    r = env.client.post("/api/devices", json={"name": f"simbike-{time.monotonic_ns()}", "serial_url": url}, headers=env.h("designer"))
    assert r.status_code == 201, r.text
    return r.json()["id"]


def test_record_an_impulse_trial_from_the_simulated_bike(env: Env, simbike: str) -> None:
    from refbike.service.trial_store import read_trial
    from refbike.store.models import StoredTrial
    from refbike.trials.analysis import analyse_recording

    c, h = env.client, env.h("reviewer")
    dev = _device(env, simbike)
    body = {"kind": "impulse", "controller": "sil", "speed_mps": 4.0, "duration_s": 7.0,
            "perturbation": {"kind": "impulse"}}
    r = c.post(f"/api/devices/{dev}/recordings", json=body, headers=h)
    assert r.status_code == 202, r.text
    job_id = r.json()["id"]
    run_one(env.sessions())
    job = c.get(f"/api/jobs/{job_id}", headers=h).json()
    assert job["status"] == "succeeded", job
    res = job["result"]
    assert res["stopped_by"] == "duration" and res["perturbations_sent"] >= 1 and res["rows"] >= 600, res
    trial = c.get(f"/api/trials/{res['trial_id']}", headers=h).json()
    # never a real recording's name, and where it came from is recorded (issue 16, item 2)
    assert trial["filename"] == f"sim{job_id:04d}_eigen_normal_sil6.5n2_14.4kph.log"
    rec_info = trial["meta"]["recording"]
    assert rec_info["simulated"] is True and rec_info["device"].startswith("simbike-") and rec_info["firmware"]
    assert rec_info["gain_table_hash"] is None  # nothing was pushed to it
    assert trial["kind"] == "impulse" and trial["controller"] == "sil" and trial["speed_mps"] == 4.0
    content = c.get(f"/api/trials/{res['trial_id']}/content", headers=h)
    lines = content.content.decode().splitlines()
    assert len(lines[0].split(",")) == 13 and all(len(line.split(",")) == 13 for line in lines[1:])
    assert content.headers["X-Content-SHA256"] == res["sha256"]
    with env.sessions()() as db:
        rec = read_trial(db.get(StoredTrial, res["trial_id"]))
    analysis = analyse_recording(rec, file=trial["filename"]).as_dict()
    omegas = [w.get("omega") or w.get("omega_rad_s") for w in analysis["weave"]]
    if not omegas:
        from refbike.trials.segmentation import detect_impulses
        pytest.fail(str(detect_impulses(rec["lean_rate"], rec["y_acceleration"], 100.0, min_quality=0)))
    assert any(o is not None and 4 <= o <= 12 for o in omegas), analysis["weave"]


@pytest.mark.own_database  # a worker thread runs beside the requests
def test_stop_ends_a_recording_and_stores_it(env: Env, simbike: str) -> None:
    c, h = env.client, env.h("designer")
    dev = _device(env, simbike)
    job_id = c.post(f"/api/devices/{dev}/recordings", json={"kind": "impulse", "controller": "sil", "speed_mps": 3.0},
                    headers=h).json()["id"]
    worker = threading.Thread(target=run_one, args=(env.sessions(),))
    worker.start()
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            job = c.get(f"/api/jobs/{job_id}", headers=h).json()
            if (job.get("result") or {}).get("seconds_recorded", 0) >= 1.0:
                break
            time.sleep(0.2)
        assert job["status"] == "running", job
        assert c.post(f"/api/devices/{dev}/recordings", json={"kind": "impulse", "controller": "sil", "speed_mps": 3.0},
                      headers=h).status_code == 409  # one recording per device at a time
        other = c.post(f"/api/recordings/{job_id}/stop", headers=env.h("reviewer"))
        assert other.status_code == 403
        assert c.post(f"/api/recordings/{job_id}/stop", headers=h).status_code == 200
    finally:
        worker.join(30)
    job = c.get(f"/api/jobs/{job_id}", headers=h).json()
    assert job["status"] == "succeeded", job
    assert job["result"]["stopped_by"] == "stop request" and job["result"]["rows"] >= 100
    trial = c.get(f"/api/trials/{job['result']['trial_id']}", headers=h).json()
    assert trial["controller"] == "sil" and trial["filename"] == f"sim{job_id:04d}_eigen_normal_sil6.5n2_10.8kph.log"
    assert c.post(f"/api/recordings/{job_id}/stop", headers=h).status_code == 409


def test_record_the_legacy_csv_stream(env: Env, csv_simbike: str) -> None:
    c, h = env.client, env.h("reviewer")
    r = c.post("/api/devices", json={"name": "old firmware", "serial_url": csv_simbike, "notes": "Teensy, legacy-csv stream"},
               headers=env.h("designer"))
    dev = r.json()["id"]
    job_id = c.post(f"/api/devices/{dev}/recordings", json={"kind": "impulse", "controller": "mm", "speed_mps": 4.0, "duration_s": 3,
                                                           "perturbation": {"kind": "impulse"}}, headers=h).json()["id"]
    run_one(env.sessions())
    job = c.get(f"/api/jobs/{job_id}", headers=h).json()
    assert job["status"] == "succeeded", job
    res = job["result"]
    assert res["source"] == "csv" and res["rows"] >= 200 and res["perturbations_sent"] == 0 and res["notes"], res
    trial = c.get(f"/api/trials/{res['trial_id']}", headers=h).json()
    assert trial["controller"] == "mm" and trial["meta"]["columns"][0] == "sil_command" and len(trial["meta"]["columns"]) == 13
    # a legacy stream cannot say whether it is simulated: recorded as unknown, named as a recording
    assert trial["meta"]["recording"]["simulated"] is None and trial["filename"].startswith(f"rec{job_id:04d}_")


def test_record_a_sine_trial(env: Env, simbike: str) -> None:
    from refbike.service.trial_store import read_trial
    from refbike.store.models import StoredTrial
    from refbike.trials.analysis import analyse_recording

    c, h = env.client, env.h("reviewer")
    dev = _device(env, simbike)
    job_id = c.post(f"/api/devices/{dev}/recordings", json={"kind": "sine", "controller": "sil", "speed_mps": 4.0, "frequency_hz": 1.0,
                                                           "duration_s": 6, "perturbation": {"kind": "sine"}}, headers=h).json()["id"]
    run_one(env.sessions())
    job = c.get(f"/api/jobs/{job_id}", headers=h).json()
    assert job["status"] == "succeeded", job
    trial = c.get(f"/api/trials/{job['result']['trial_id']}", headers=h).json()
    assert trial["filename"] == f"sim{job_id:04d}_bode_normal_4mps_1.0Hz.log" and trial["frequency_hz"] == 1.0
    with env.sessions()() as db:
        rec = read_trial(db.get(StoredTrial, trial["id"]))
    bode = analyse_recording(rec, file=trial["filename"]).as_dict()["bode"]
    assert bode, "no sine segment found"


def test_model_matching_without_a_table_fails_and_stores_nothing(env: Env, simbike: str) -> None:
    c, h = env.client, env.h("reviewer")
    before = len(c.get("/api/trials", headers=h).json())
    dev = _device(env, simbike)
    job_id = c.post(f"/api/devices/{dev}/recordings", json={"kind": "impulse", "controller": "mm", "speed_mps": 4.0, "duration_s": 1},
                    headers=h).json()["id"]
    run_one(env.sessions())
    job = c.get(f"/api/jobs/{job_id}", headers=h).json()
    assert job["status"] == "failed" and job["error"]["field"] == "controller" and "push a gain table" in job["message"]
    assert len(c.get("/api/trials", headers=h).json()) == before


def test_a_sine_recording_needs_its_frequency(env: Env) -> None:
    dev = _device(env, "loop://")
    r = env.client.post(f"/api/devices/{dev}/recordings", json={"kind": "sine", "controller": "sil", "speed_mps": 4.0},
                        headers=env.h("reviewer"))
    assert r.status_code == 422 and "frequency_hz" in r.text
