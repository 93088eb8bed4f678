"""Issue 14 items 1, 7 and 8: device URLs, credentials after a password change, file names.

Every refusal is checked to leave nothing behind (no row, no file).
"""

from __future__ import annotations

import pytest
from sqlalchemy import func, select

from refbike.service.jobs import run_one
from refbike.store.models import Device, Push
from refbike.store.models import StoredTrial as Trial
from svc_support import PASSWORDS, Env, confirmed_push, make_env, teensy_log

BAD_URLS = ["spy:///tmp/x?file=/tmp/victim", "hwgrep://.*", "alt:///dev/ttyS0?class=PosixPollSerial", "/etc/passwd",
            "socket://192.0.2.1:80", "socket://127.0.0.1@evil.example:80", "SOCKET://127.0.0.1:5760",
            " /dev/ttyACM0", "socket://127.0.0.1:5760?logging=debug", "127.0.0.1:5760", "rfc2217://evil.example:1"]


def raw_upload(env: Env, name: str, content: bytes, headers: dict[str, str]):
    """A multipart upload with the name's bytes as they are (httpx would percent-encode LF, CR and quotes)."""
    boundary = "refbike-test-boundary"
    body = (f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="'.encode() + name.encode()
            + b'"\r\nContent-Type: application/octet-stream\r\n\r\n' + content + f"\r\n--{boundary}--\r\n".encode())
    return env.client.post("/api/trials", content=body,
                           headers={**headers, "Content-Type": f"multipart/form-data; boundary={boundary}"})


def _count(env: Env, model) -> int:
    with env.sessions()() as db:
        return db.scalar(select(func.count()).select_from(model))


@pytest.fixture
def strict_env(migrated_url: str):
    """An app with the default device policy (no loop://)."""
    yield from make_env(migrated_url, device_allow_loop=False)


@pytest.mark.parametrize("url", BAD_URLS)
def test_device_urls_refused_at_registration(strict_env: Env, url: str) -> None:
    c, h = strict_env.client, strict_env.h("designer")
    r = c.post("/api/devices", json={"name": "d", "serial_url": url}, headers=h)
    assert r.status_code == 422 and r.json()["field"] == "serial_url", r.text
    ok = c.post("/api/devices", json={"name": "ok", "serial_url": "/dev/ttyACM0"}, headers=h).json()
    r = c.patch(f"/api/devices/{ok['id']}", json={"version": 1, "serial_url": url}, headers=h)
    assert r.status_code == 422 and r.json()["field"] == "serial_url"
    assert _count(strict_env, Device) == 1 and c.get(f"/api/devices/{ok['id']}", headers=h).json()["serial_url"] == "/dev/ttyACM0"


def test_loop_needs_the_test_setting(strict_env: Env) -> None:
    r = strict_env.client.post("/api/devices", json={"name": "l", "serial_url": "loop://"}, headers=strict_env.h("admin"))
    assert r.status_code == 422 and "tests only" in r.json()["detail"]


def test_a_stored_bad_url_is_refused_at_open(env: Env, tmp_path) -> None:
    """A row written around the API (an old database) still cannot make a push write a file."""
    from refbike.service.routers.gain_tables import router  # noqa: F401  (the app is built)
    from svc_support import seed_world

    world = seed_world(env)
    victim = tmp_path / "victim"
    victim.write_bytes(b"precious")
    with env.sessions()() as db:
        db.get(Device, world["device"]).serial_url = f"spy://loop://?file={victim}"
        db.commit()
    c, h = env.client, env.h("admin")
    device = c.get(f"/api/devices/{world['device']}", headers=h).json()
    table = c.get(f"/api/gain-tables/{world['design_table']}", headers=h).json()
    push = c.post(f"/api/devices/{device['id']}/pushes", json=confirmed_push(device, table), headers=h).json()
    while run_one(env.sessions()) is not None:
        pass
    with env.sessions()() as db:
        row = db.get(Push, push["id"])
        assert row.outcome == "failed" and "DeviceUrlRefused" in row.detail, row.detail
    assert victim.read_bytes() == b"precious"


def _password_change_revokes(env: Env, change) -> None:
    c = env.client
    tok = c.post("/api/auth/tokens", json={"name": "script"}, headers=env.h("viewer")).json()["token"]
    assert c.get("/api/auth/me", headers={"Authorization": f"Bearer {tok}"}).status_code == 200
    change()
    for token in (tok, env.tokens["viewer"]):
        assert c.get("/api/auth/me", headers={"Authorization": f"Bearer {token}"}).status_code == 401


def test_bearer_tokens_revoked_by_own_password_change(env: Env) -> None:
    new = "a-brand-new-password"
    _password_change_revokes(env, lambda: env.client.post(
        "/api/auth/password", json={"current_password": PASSWORDS["viewer"], "new_password": new},
        headers=env.h("viewer")).raise_for_status())
    assert env.client.post("/api/auth/login", json={"username": "viewer", "password": new}).status_code == 200


def test_bearer_tokens_revoked_by_admin_reset(env: Env) -> None:
    _password_change_revokes(env, lambda: env.client.patch(
        f"/api/users/{env.user_ids['viewer']}", json={"password": "reset-by-the-admin"},
        headers=env.h("admin")).raise_for_status())
    assert env.client.get("/api/auth/me", headers=env.h("admin")).status_code == 200  # the admin's own stay


@pytest.mark.parametrize("name", ["a\nb.log", "a\x00b.log", "a\rb.log", "evil\u202egol.csv", "tab\there.log", "\x1b[31m.log"])
def test_control_characters_in_file_names_refused(env: Env, name: str) -> None:
    r = raw_upload(env, name, teensy_log(1), env.h("reviewer"))
    if r.status_code == 400:  # a raw LF or CR ends the part's header line: the multipart parser refuses the body
        assert "\n" in name or "\r" in name, r.text
    else:
        assert r.status_code == 422 and r.json()["field"] == "file", r.text
    assert _count(env, Trial) == 0


@pytest.mark.parametrize("sent, stored", [
    ("Prüfung fahrt.log", "Prüfung fahrt.log"),
    ("Pru\u0308fung.log", "Prüfung.log"),  # decomposed -> NFC
    ("../../etc/試験.log", "試験.log"),
    ("C:\\Users\\lab\\ラン 1.log", "ラン 1.log"),
    ("semi;colon 'quote'.log", "semi;colon 'quote'.log"),
])
def test_file_names_normalised_and_downloadable(env: Env, sent: str, stored: str) -> None:
    from urllib.parse import quote

    c, h = env.client, env.h("reviewer")
    r = c.post("/api/trials", files={"file": (sent, teensy_log(2))}, headers=h)
    assert r.status_code == 201, r.text
    assert r.json()["filename"] == stored
    d = c.get(f"/api/trials/{r.json()['id']}/content", headers=h)
    assert d.status_code == 200 and d.content == teensy_log(2)
    disposition = d.headers["content-disposition"]
    assert disposition.isascii() and f"filename*=UTF-8''{quote(stored, safe='')}" in disposition


def test_names_stored_before_cleaning_still_download(env: Env) -> None:
    c, h = env.client, env.h("reviewer")
    tid = c.post("/api/trials", files={"file": ("x.log", teensy_log(3))}, headers=h).json()["id"]
    with env.sessions()() as db:
        db.get(Trial, tid).filename = "line\nbreak\u00e9.log"
        db.commit()
    d = c.get(f"/api/trials/{tid}/content", headers=h)
    assert d.status_code == 200 and "\n" not in d.headers["content-disposition"]


@pytest.mark.parametrize("legacy", [False, True])
def test_reachability_probe_refuses_a_stored_bad_url(env: Env, tmp_path, legacy: bool) -> None:
    victim = tmp_path / "victim"
    victim.write_bytes(b"precious")
    c, h = env.client, env.h("admin")
    dev = c.post("/api/devices", json={"name": "r", "serial_url": "/dev/ttyACM0", "notes": "legacy-csv" if legacy else ""},
                 headers=h).json()
    with env.sessions()() as db:
        db.get(Device, dev["id"]).serial_url = f"spy://loop://?file={victim}"
        db.commit()
    r = c.get(f"/api/devices/{dev['id']}/reachability", headers=h)
    assert r.status_code == 200 and r.json()["reachable"] is False and "not allowed" in r.json()["detail"], r.text
    assert victim.read_bytes() == b"precious"
