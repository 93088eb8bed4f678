"""The demo's simulated bike: on port 5760 when free, on another port when taken, registered with the port used."""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import time
import urllib.request

import pytest
from sqlalchemy import select

from device_bridge.push import connect
from device_bridge.transport import SerialTransport
from refbike.service.demo import SIMULATED_BIKE, load_demo_data
from refbike.service.demo_bike import start_simulated_bike
from refbike.store.models import Device


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _answers(url: str) -> bool:
    with SerialTransport(url) as link:
        return connect(link).protocol_version >= 1


@pytest.mark.parametrize("taken", [False, True])
def test_the_bike_listens_on_the_preferred_port_or_another(taken: bool) -> None:
    port = _free_port()
    holder = socket.socket()
    if taken:  # another program on the port: it accepts connections but is no bike
        holder.bind(("127.0.0.1", port))
        holder.listen()
    proc, url, moved = start_simulated_bike(port)
    try:
        assert moved is taken
        assert (url == f"socket://127.0.0.1:{port}") is not taken
        assert _answers(url)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        holder.close()


def test_the_demo_device_is_registered_with_the_url_used(env) -> None:
    with env.client.app.state.sessionmaker() as db:
        load_demo_data(db, simulated_bike_url="socket://127.0.0.1:5760")
        load_demo_data(db, simulated_bike_url="socket://127.0.0.1:41234")  # the next start found 5760 taken
        device = db.scalar(select(Device).where(Device.name == SIMULATED_BIKE))
        assert device.serial_url == "socket://127.0.0.1:41234" and device.version == 2


@pytest.mark.slow
def test_serve_demo_with_5760_taken_gives_a_working_bike(tmp_path) -> None:
    holder = socket.socket()
    try:
        holder.bind(("127.0.0.1", 5760))
        holder.listen()
    except OSError:
        pass  # someone else holds it: taken all the same
    port = _free_port()
    env = {k: v for k, v in os.environ.items() if k != "DATABASE_URL"}
    log = tmp_path / "serve.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen([sys.executable, "-m", "refbike.cli", "serve", "--demo", "--port", str(port),
                                 "--data-dir", str(tmp_path / "data")], stdout=out, stderr=subprocess.STDOUT, env=env)
    try:
        deadline = time.monotonic() + 120
        while "RefBike demo admin" not in log.read_text() or not _healthy(port):
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.2)  # readiness polling
        text = log.read_text()
        m = re.search(r"simulated bike at (socket://127\.0\.0\.1:(\d+)) \(device 'simulated bike'; port 5760 is taken\)", text)
        assert m and m.group(2) != "5760", text
        user, password = re.search(r"user '([^']+)', password '([^']+)'", text).groups()
        req = urllib.request.Request(f"http://127.0.0.1:{port}/api/auth/login", method="POST",
                                     data=json.dumps({"username": user, "password": password}).encode(),
                                     headers={"Content-Type": "application/json"})
        with urllib.request.urlopen(req, timeout=10) as r:
            cookie = r.headers["set-cookie"].split(";", 1)[0]
        with urllib.request.urlopen(urllib.request.Request(f"http://127.0.0.1:{port}/api/devices",
                                                           headers={"Cookie": cookie}), timeout=10) as r:
            devices = json.load(r)
        assert [d["serial_url"] for d in devices if d["name"] == SIMULATED_BIKE] == [m.group(1)]
        assert _answers(m.group(1))
    finally:
        proc.terminate()
        proc.wait(timeout=20)
        holder.close()


def _healthy(port: int) -> bool:
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/health", timeout=2) as r:
            return r.status == 200
    except OSError:
        return False
