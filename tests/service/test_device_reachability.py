"""GET /api/devices/{id}/reachability: a HELLO (or a telemetry line from legacy firmware) answers it."""

from __future__ import annotations

import socket

from device_bridge.simbike.firmware import SimulatedFirmware
from device_bridge.simbike.server import BikeServer
from svc_support import Env


def _register(env: Env, name: str, url: str, notes: str = "") -> int:
    r = env.client.post("/api/devices", json={"name": name, "serial_url": url, "notes": notes}, headers=env.h("admin"))
    assert r.status_code == 201, r.text
    return r.json()["id"]


def _reach(env: Env, device_id: int) -> dict:
    r = env.client.get(f"/api/devices/{device_id}/reachability", headers=env.h("reviewer"))
    assert r.status_code == 200, r.text
    return r.json()


def test_reachability_of_a_bike_a_legacy_stream_and_a_dead_port(env: Env) -> None:
    with BikeServer(SimulatedFirmware(None), "socket://127.0.0.1:0") as bike, \
            BikeServer(SimulatedFirmware(None), "socket://127.0.0.1:0", telemetry_format="csv") as legacy:
        up = _reach(env, _register(env, "bike", bike.url))
        old = _reach(env, _register(env, "old bike", legacy.url, notes="legacy-csv firmware"))
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        dead_url = f"socket://127.0.0.1:{s.getsockname()[1]}"  # nothing listens once closed
    down = _reach(env, _register(env, "gone", dead_url))
    assert up["reachable"] and "HELLO" in up["detail"] and up["firmware"].startswith("simbike")
    assert old["reachable"] and old["firmware"] is None
    assert not down["reachable"] and down["detail"]
    assert env.client.get("/api/devices/999/reachability", headers=env.h("reviewer")).status_code == 404
