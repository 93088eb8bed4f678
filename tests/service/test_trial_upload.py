"""An upload is parsed off the event loop, by the bounded-memory scan."""

from __future__ import annotations

import asyncio

import refbike.service.trial_store as trial_store
from svc_support import Env, teensy_log


def test_an_upload_is_parsed_in_a_worker_thread(env: Env, monkeypatch) -> None:
    seen: list[bool] = []
    scan = trial_store.scan_recording

    def watched(*args, **kwargs):
        try:
            asyncio.get_running_loop()
            seen.append(True)   # on the event loop: every other request waits for the parse
        except RuntimeError:
            seen.append(False)
        return scan(*args, **kwargs)

    monkeypatch.setattr(trial_store, "scan_recording", watched)
    r = env.client.post("/api/trials", files={"file": ("eigen_mm_sil6.5n2_10.8kph.log", teensy_log(3))},
                        headers=env.h("reviewer"))
    assert r.status_code == 201, r.text
    assert seen == [False]
    assert r.json()["meta"]["rows"] > 0 and r.json()["speed_mps"] == 3.0
