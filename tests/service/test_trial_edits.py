"""A mis-tagged upload is no dead end: its metadata is corrected (old values in the audit log),
and trials are archived and restored, never deleted (issue 16, item 1)."""

from __future__ import annotations

from svc_support import Env, teensy_log


def _upload(env: Env, name: str = "run3_tuesday.log", seed: int = 0) -> dict:
    r = env.client.post("/api/trials", files={"file": (name, teensy_log(seed))}, headers=env.h("reviewer"))
    assert r.status_code == 201, r.text
    return r.json()


def test_a_mis_tagged_trial_is_corrected_with_the_old_values_kept(env: Env) -> None:
    c, h = env.client, env.h("reviewer")
    t = _upload(env)
    assert t["kind"] is None and t["notes"] == "" and t["archived"] is False
    # a sine trial needs its frequency: refused naming the field, nothing changed
    r = c.patch(f"/api/trials/{t['id']}", json={"kind": "sine", "controller": "mm", "speed_mps": 4}, headers=h)
    assert r.status_code == 422 and r.json()["field"] == "frequency_hz"
    assert c.get(f"/api/trials/{t['id']}", headers=h).json()["kind"] is None
    r = c.patch(f"/api/trials/{t['id']}", json={"kind": "impulse", "controller": "sil", "speed_mps": 3.0, "notes": "renamed on the laptop"},
                headers=h)
    assert r.status_code == 200, r.text
    fixed = r.json()
    assert (fixed["kind"], fixed["controller"], fixed["speed_mps"], fixed["notes"]) == ("impulse", "sil", 3.0, "renamed on the laptop")
    assert fixed["meta"]["metadata"]["kind"] == "impulse" and fixed["meta"]["metadata"]["source"] == "edited"
    # the analysis now reads it as an impulse trial
    series = c.get(f"/api/plots/trials/{t['id']}/series", headers=h).json()
    assert series["kind"] == "impulse"
    (event,) = c.get(f"/api/trials/{t['id']}/history", headers=env.h("viewer")).json()
    assert event["action"] == "trial_changed" and event["user_id"] == env.user_ids["reviewer"]
    assert event["detail"]["old"] == {"kind": None, "controller": None, "speed_mps": None, "notes": ""}
    assert event["detail"]["new"]["kind"] == "impulse"
    # hostile input is refused: unknown fields, out-of-range speeds, a viewer
    assert c.patch(f"/api/trials/{t['id']}", json={"filename": "x.log"}, headers=h).status_code == 422
    assert c.patch(f"/api/trials/{t['id']}", json={"speed_mps": -1}, headers=h).status_code == 422
    assert c.patch(f"/api/trials/{t['id']}", json={"notes": "x"}, headers=env.h("viewer")).status_code == 403


def test_archived_trials_are_hidden_from_the_review_and_restored(env: Env) -> None:
    c, h = env.client, env.h("reviewer")
    t = _upload(env, "unknown.log", seed=3)
    ids = lambda m: {x["trial_id"] for x in m["weave"] + m["bode"] + m["skipped"]}  # noqa: E731
    assert t["id"] in ids(c.get("/api/plots/review", headers=h).json())  # listed as skipped: kind unknown
    r = c.post(f"/api/trials/{t['id']}/archive", json={"reason": "duplicate session"}, headers=h)
    assert r.status_code == 200 and r.json()["archived"] is True and r.json()["archived_at"]
    assert c.post(f"/api/trials/{t['id']}/archive", json={}, headers=h).status_code == 409
    listed = {x["id"]: x for x in c.get("/api/trials", headers=h).json()}
    assert listed[t["id"]]["archived"] is True  # never deleted: still listed, marked
    assert t["id"] not in ids(c.get("/api/plots/review", headers=h).json())
    r = c.post(f"/api/trials/{t['id']}/restore", json={}, headers=h)
    assert r.status_code == 200 and r.json()["archived"] is False
    assert [e["action"] for e in c.get(f"/api/trials/{t['id']}/history", headers=h).json()] == ["trial_archived", "trial_restored"]
    assert t["id"] in ids(c.get("/api/plots/review", headers=h).json())
