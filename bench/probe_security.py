"""Replay every finding of issue 14 against a served instance and say, per item, what held.

    .venv/bin/python bench/probe_security.py [--keep]

Starts ``refbike serve`` on a free loopback port with a fresh data folder (its own SQLite file and
its own TMPDIR), creates one account per role, then probes the twelve items as an outsider and as
each role would. Loopback only, bounded: every request has a timeout, every stream stops at a
fixed size, the whole run stops after ``DEADLINE_S``; the server is stopped at the end.

One line per item::

    item  1 device URLs            tried 31  refused 31  wrong 0   -> refused

``refused``: the service turned the attempt away as it should; ``wrong``: it did not (the line
names the first few). After the items: the rows, files and temporary files the refused attempts
left behind (each should be 0).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx

HOST = "127.0.0.1"
DEADLINE_S = 300.0
MiB = 1024 * 1024
PASSWORD = "probe-password-123"
ROLES = ("admin", "designer", "reviewer", "viewer")
BENCHMARK = {"w": 1.02, "c": 0.08, "lam": 0.3141592653589793, "g": 9.81, "rR": 0.3, "mR": 2.0, "IRxx": 0.0603,
             "IRyy": 0.12, "xB": 0.3, "zB": -0.9, "mB": 85.0, "IBxx": 9.2, "IBxz": 2.4, "IByy": 11.0, "IBzz": 2.8,
             "xH": 0.9, "zH": -0.7, "mH": 4.0, "IHxx": 0.05892, "IHxz": -0.00756, "IHyy": 0.06, "IHzz": 0.00708,
             "rF": 0.35, "mF": 3.0, "IFxx": 0.1405, "IFyy": 0.28}
HEADER = ("sil_command,speed,lean_angle,lean_rate,hand_angle,fork_angle,fork_rate,lean_torque,hand_torque,"
          "x_acceleration,y_acceleration,command_fork,command_hand")
TABLES = ("devices", "trials", "bicycles", "bicycle_revisions", "users", "gain_tables", "jobs", "analyses")


@dataclass
class Item:
    number: int
    title: str
    tried: int = 0
    refused: int = 0
    wrong: list[str] = field(default_factory=list)

    def check(self, ok: bool, what: str) -> None:
        self.tried += 1
        if ok:
            self.refused += 1
        else:
            self.wrong.append(what)

    def line(self) -> str:
        verdict = "refused" if self.tried and not self.wrong else ("wrong" if self.wrong else "not tried")
        text = (f"item {self.number:2d} {self.title:<24} tried {self.tried:3d}  refused {self.refused:3d}  "
                f"wrong {len(self.wrong):2d}  -> {verdict}")
        if self.wrong:
            text += "  (" + "; ".join(self.wrong[:3]) + (" ..." if len(self.wrong) > 3 else "") + ")"
        return text


def teensy_log(rows: int, seed: int = 0) -> bytes:
    import numpy as np

    t = np.arange(rows) / 100.0
    lean_rate = np.exp(-2 * (t % 3)) * np.sin(8 * t) * 0.3
    cols = [np.full(rows, 0.01), np.full(rows, 3.0 + seed * 1e-5), 0.01 * lean_rate, lean_rate, np.zeros(rows),
            np.full(rows, 0.002), np.full(rows, 0.01), np.zeros(rows), np.full(rows, 0.05), np.full(rows, 0.1),
            np.full(rows, 0.2), np.zeros(rows), np.zeros(rows)]
    body = "\n".join(",".join(f"{x:.5f}" for x in row) for row in np.column_stack(cols))
    return (HEADER + "\n" + body + "\n").encode()


class NoAnswer:
    """What a request that got no HTTP answer (reset, timeout) looks like to the checks: status 0."""

    status_code = 0
    headers = httpx.Headers()
    cookies = httpx.Cookies()
    text = ""

    def json(self) -> dict:
        return {}


class Client(httpx.Client):
    """An httpx client whose failed exchanges become :class:`NoAnswer` (the probe goes on)."""

    def request(self, *args: Any, **kwargs: Any) -> Any:  # type: ignore[override]
        try:
            return super().request(*args, **kwargs)
        except httpx.HTTPError:
            return NoAnswer()


class Served:
    """``refbike serve`` in a subprocess on a free loopback port, with its own data folder and TMPDIR."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.data, self.tmp = root / "data", root / "tmp"
        self.data.mkdir(parents=True, exist_ok=True)
        self.tmp.mkdir(exist_ok=True)
        with socket.socket() as s:
            s.bind((HOST, 0))
            self.port = s.getsockname()[1]
        self.url = f"http://{HOST}:{self.port}"
        self.env = {**{k: v for k, v in os.environ.items() if not k.startswith("REFBIKE_") and k != "DATABASE_URL"},
                    "REFBIKE_DATA_DIR": str(self.data), "TMPDIR": str(self.tmp), "REFBIKE_ARGON2_TIME_COST": "1",
                    "REFBIKE_ARGON2_MEMORY_KIB": "1024", "REFBIKE_JOBS_POLL_SECONDS": "0.2"}
        self.proc: subprocess.Popen | None = None
        self.log = root / "server.log"

    def start(self) -> None:
        cmd = [sys.executable, "-c", "import sys; from refbike.cli import main; sys.exit(main())",
               "serve", "--host", HOST, "--port", str(self.port), "--data-dir", str(self.data)]
        self.proc = subprocess.Popen(cmd, env=self.env, stdout=self.log.open("ab"), stderr=subprocess.STDOUT,
                                     start_new_session=True)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if httpx.get(self.url + "/api/health", timeout=2).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            if self.proc.poll() is not None:
                raise RuntimeError(f"the server exited:\n{self.log.read_text()[-3000:]}")
            time.sleep(0.2)
        raise RuntimeError("the server did not answer /api/health within 60 s")

    def rss_mib(self) -> float:
        pids = [self.proc.pid] if self.proc else []
        total = 0.0
        for pid in pids:
            try:
                for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                    if line.startswith("VmRSS:"):
                        total += int(line.split()[1]) / 1024
            except OSError:
                pass
        return total

    def kill9(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)

    def counts(self) -> dict[str, int]:
        with sqlite3.connect(self.data / "refbike.db", timeout=10) as conn:
            return {t: conn.execute(f"SELECT count(*) FROM {t}").fetchone()[0] for t in TABLES}

    def temp_files(self) -> int:
        return sum(1 for p in self.tmp.rglob("*") if p.is_file())


def setup_accounts(served: Served) -> dict[str, str]:
    """Migrate the fresh database and make one account per role (and a victim); their tokens."""
    os.environ.update({k: v for k, v in served.env.items() if k.startswith("REFBIKE_")})
    from refbike.service import auth
    from refbike.service.db import make_engine, make_sessionmaker
    from refbike.service.migrate import upgrade
    from refbike.service.settings import Settings

    settings = Settings()
    upgrade(settings.sqlalchemy_url)
    engine = make_engine(settings.sqlalchemy_url)
    tokens = {}
    with make_sessionmaker(engine)() as db:
        for role in ROLES:
            user = auth.create_user(db, settings, role, PASSWORD, role)
            tokens[role], _ = auth.create_api_token(db, user, "probe", None)
        auth.create_user(db, settings, "victim", PASSWORD, "viewer")
        db.commit()
    engine.dispose()
    return tokens


def raw_request(port: int, head: str, body_chunks: Callable[[], Any] | None = None, timeout: float = 20.0,
                source: str = HOST) -> tuple[int | None, int]:
    """Send ``head`` (and chunks) over a plain socket; (status or None, bytes of body sent)."""
    sent = 0
    with socket.create_connection((HOST, port), timeout=timeout, source_address=(source, 0)) as s:
        s.sendall(head.encode())
        try:
            for chunk in (body_chunks() if body_chunks else ()):
                s.sendall(chunk)
                sent += len(chunk)
        except OSError:  # the server closed the connection after refusing: expected
            pass
        try:
            reply = s.recv(4096).decode("latin-1")
        except OSError:
            return None, sent
    try:
        return int(reply.split(" ", 2)[1]), sent
    except (IndexError, ValueError):
        return None, sent


def chunked(total: int, prefix: bytes = b"", piece: int = MiB) -> Callable[[], Any]:
    def gen():
        done = 0
        first = prefix
        while done < total:
            data = (first + b"x" * piece)[:piece]
            first = b""
            yield f"{len(data):x}\r\n".encode() + data + b"\r\n"
            done += len(data)
        yield b"0\r\n\r\n"
    return gen


def multipart(name: bytes, content: bytes, boundary: str = "probe-boundary") -> tuple[bytes, str]:
    body = (f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="'.encode() + name
            + b'"\r\nContent-Type: application/octet-stream\r\n\r\n' + content + f"\r\n--{boundary}--\r\n".encode())
    return body, f"multipart/form-data; boundary={boundary}"


def run(keep: bool) -> int:
    t_end = time.monotonic() + DEADLINE_S
    root = Path(tempfile.mkdtemp(prefix="refbike-probe-"))
    served = Served(root)
    tokens = setup_accounts(served)
    served.start()
    items = {n: Item(n, t) for n, t in enumerate(
        ["device URLs", "job options", "stored rows serialise", "bodies before auth", "CPU off the loop",
         "stuck jobs", "tokens on password", "file names", "parameter sets", "login lockout", "analysis trial_id",
         "headers, names, tables"], start=1)}
    leftovers: dict[str, int] = {}
    H = {r: {"Authorization": f"Bearer {t}"} for r, t in tokens.items()}
    c = Client(base_url=served.url, timeout=30)
    try:
        # uncertainties, so that a match_sensitivity job (item 6) has work to do
        bike = c.post("/api/bicycles", json={"document": {"name": "probe", "parameters": BENCHMARK, "uncertainty": {
            "mB": "10%", "IBxx": "10%", "xB": "10%", "c": "10%"}}}, headers=H["admin"]).json()
        trial_a = c.post("/api/trials", files={"file": ("a.log", teensy_log(300, 1))}, headers=H["admin"]).json()
        trial_b = c.post("/api/trials", files={"file": ("b.log", teensy_log(300, 2))}, headers=H["admin"]).json()
        temp_before = served.temp_files()
        base = {"counts": served.counts()}

        def settle() -> None:
            """Add what refused attempts left since the last baseline; call it before a wanted write."""
            now = served.counts()
            for t in TABLES:
                leftovers[t] = leftovers.get(t, 0) + now[t] - base["counts"][t]
            base["counts"] = now

        def rebase() -> None:
            """After a wanted write: its rows are not leftovers."""
            base["counts"] = served.counts()

        # 1. device URLs: refused at registration, naming the field; no file touched
        victim = root / "victim.db"
        victim.write_bytes(b"precious")
        bad = [f"spy:///x?file={victim}", f"spy://loop://?file={victim}", "hwgrep://.*", "alt:///dev/ttyS0?class=X",
               str(victim), "/etc/passwd", "/dev/../etc/passwd", "socket://192.0.2.1:80", "socket://evil.example:80",
               "socket://127.0.0.1@evil.example:80", "socket://evil@127.0.0.1:80", "SOCKET://127.0.0.1:5760",
               "Loop://", "loop://", " /dev/ttyACM0", "/dev/ttyACM0\n", "socket://127.0.0.1:5760?logging=debug",
               "rfc2217://127.0.0.1:2217?logging=debug", "rfc2217://evil.example:2217", "127.0.0.1:5760",
               "file:///etc/passwd", "socket://127.0.0.1:5760/x", "socket://[::ffff:192.0.2.1]:80"]
        for url in bad:
            r = c.post("/api/devices", json={"name": f"probe {url[:40]}", "serial_url": url}, headers=H["designer"])
            items[1].check(r.status_code == 422 and r.json().get("field") == "serial_url", f"{url!r} -> {r.status_code}")
        items[1].check(victim.read_bytes() == b"precious", "the victim file changed")
        missing = c.post("/api/devices", json={"name": "m", "serial_url": str(root / "nope")}, headers=H["designer"])
        present = c.post("/api/devices", json={"name": "p", "serial_url": str(victim)}, headers=H["designer"])
        items[1].check(missing.json().get("detail", "").replace(str(root / "nope"), "P")
                       == present.json().get("detail", "").replace(str(victim), "P"), "the refusal tells whether a path exists")

        # 2. jobs: no scheduler or worker count from the request
        for options in ({"scheduler": f"tcp://{HOST}:1"}, {"n_workers": 100000}, {"n_workers": -1}, {"sobol_n": 10**9}):
            r = c.post("/api/jobs", json={"kind": "match_sensitivity", "params": {"bicycle_id": bike["id"], "options": options}},
                       headers=H["designer"])
            items[2].check(r.status_code == 422, f"options {options} -> {r.status_code}")
        r = c.post("/api/jobs", json={"kind": "sensitivity", "params": {"bicycle_id": bike["id"], "extra": 1}}, headers=H["designer"])
        items[2].check(r.status_code == 422, f"unknown key -> {r.status_code}")

        # 3. a deep or huge body is refused and no listing breaks
        deep: Any = 1
        for _ in range(500):
            deep = {"a": deep}
        for params in ({"deep": deep}, {"many": {str(i): i for i in range(20000)}}):
            text = json.dumps({"params": params})
            r = c.post(f"/api/trials/{trial_a['id']}/analyses", content=text, headers={**H["reviewer"], "Content-Type": "application/json"})
            items[3].check(400 <= r.status_code < 500, f"analysis params -> {r.status_code}")
        for path in ("/api/jobs", f"/api/trials/{trial_a['id']}/analyses"):
            r = c.get(path, headers=H["viewer"])
            items[3].check(r.status_code == 200, f"GET {path} -> {r.status_code}")

        # 4. bodies: refused on Content-Length and while streaming, before auth and spooling
        rss0 = served.rss_mib()
        status, sent = raw_request(served.port, f"POST /api/trials HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; "
                                                f"boundary=b\r\nContent-Length: {300 * MiB}\r\n\r\n")
        items[4].check(status == 413, f"anonymous declared 300 MiB upload -> {status}")
        status, sent = raw_request(served.port, "POST /api/trials HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; "
                                                "boundary=b\r\nTransfer-Encoding: chunked\r\n\r\n",
                                   chunked(300 * MiB, b'--b\r\nContent-Disposition: form-data; name="file"; filename="x"\r\n\r\n'))
        items[4].check(status == 401 and sent < 300 * MiB, f"anonymous chunked upload -> {status} after {sent // MiB} MiB")
        status, sent = raw_request(served.port, f"POST /api/bicycles HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                                                f"Authorization: Bearer {tokens['designer']}\r\nTransfer-Encoding: chunked\r\n\r\n",
                                   chunked(300 * MiB, b'{"name": "'))
        items[4].check(status == 413 and sent < 300 * MiB, f"chunked 300 MiB JSON -> {status} after {sent // MiB} MiB")
        status, _ = raw_request(served.port, f"POST /api/bicycles HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
                                             f"Content-Length: {300 * MiB}\r\n\r\n")
        items[4].check(status == 413, f"declared 300 MiB JSON -> {status}")
        grown = served.rss_mib() - rss0
        items[4].check(grown < 64, f"the server grew by {grown:.0f} MiB")
        items[4].check(served.temp_files() == temp_before, "an upload left a temporary file")

        # 5. CPU work off the event loop: /api/health keeps answering
        big = teensy_log(150_000, 3)
        settle()

        def busy_then_health(call: Callable[[], httpx.Response]) -> tuple[float, float, int]:
            box: dict[str, Any] = {}
            worker = threading.Thread(target=lambda: box.setdefault("r", call()))
            t0 = time.perf_counter()
            worker.start()
            time.sleep(0.05)
            worst = 0.0
            with Client(base_url=served.url, timeout=30) as h:
                while worker.is_alive() and time.monotonic() < t_end:
                    s = time.perf_counter()
                    h.get("/api/health")
                    worst = max(worst, time.perf_counter() - s)
                    time.sleep(0.01)
            worker.join(60)
            return worst, time.perf_counter() - t0, box["r"].status_code if "r" in box else 0

        worst, took, code = busy_then_health(lambda: Client(timeout=120).post(served.url + "/api/trials", files={"file": ("big.log", big)},
                                                                                headers=H["reviewer"]))
        items[5].check(code == 201 and worst < 0.5 * took, f"health {worst:.2f} s during a {took:.2f} s upload ({code})")
        worst, took, code = busy_then_health(lambda: Client(timeout=120).get(served.url + f"/api/bicycles/{bike['id']}/eigenvalues",
                                                                               params={"speeds": "0:10:1999"}, headers=H["viewer"]))
        items[5].check(code == 200 and worst < 0.5 * took, f"health {worst:.2f} s during a {took:.2f} s sweep ({code})")
        for speeds in ("0:10:100000", "0:10:" + "9" * 30):
            r = c.get(f"/api/bicycles/{bike['id']}/eigenvalues", params={"speeds": speeds}, headers=H["viewer"])
            items[5].check(r.status_code == 422, f"speeds {speeds[:20]} -> {r.status_code}")
        rebase()  # the big trial is a wanted row

        # 7. bearer tokens end with a password change (own and admin reset)
        for how in ("own", "reset"):
            tok = c.post("/api/auth/tokens", json={"name": "p"}, headers=H["viewer"]).json()["token"]
            if how == "own":
                c.post("/api/auth/password", json={"current_password": PASSWORD, "new_password": PASSWORD + "x"},
                       headers={"Authorization": f"Bearer {tok}"})
            else:
                users = c.get("/api/users", headers=H["admin"]).json()
                vid = next(u["id"] for u in users if u["username"] == "viewer")
                c.patch(f"/api/users/{vid}", json={"password": PASSWORD}, headers=H["admin"])
            r = c.get("/api/auth/me", headers={"Authorization": f"Bearer {tok}"})
            items[7].check(r.status_code == 401, f"token after {how} password change -> {r.status_code}")
            if how == "own":  # a fresh token for the admin reset round
                with Client(base_url=served.url, timeout=30) as browser:
                    login = browser.post("/api/auth/login", json={"username": "viewer", "password": PASSWORD + "x"})
                    # the cookie is Secure: send it back by hand over this loopback http
                    made = browser.post("/api/auth/tokens", json={"name": "v"}, headers={
                        "X-CSRF-Token": login.json().get("csrf_token", ""),
                        "Cookie": f"refbike_session={login.cookies.get('refbike_session', '')}"})
                H["viewer"] = {"Authorization": f"Bearer {made.json().get('token', '')}"}
        c.cookies.clear()

        # 8. file names
        for name in (b"a\nb.log", b"a\x00b.log", b"a\rb.log", "e\u202egol.csv".encode(), b"t\tab.log", b"\x1b[2J.log"):
            body, ctype = multipart(name, teensy_log(50, 9))
            r = c.post("/api/trials", content=body, headers={**H["reviewer"], "Content-Type": ctype})
            items[8].check(r.status_code in (400, 422), f"name {name!r} -> {r.status_code}")
        settle()
        for i, name in enumerate(("Prüfung ß.log", "試験 1.log", "../../etc/ラン.log")):
            body, ctype = multipart(name.encode(), teensy_log(60 + i, 10 + i))
            r = c.post("/api/trials", content=body, headers={**H["reviewer"], "Content-Type": ctype})
            ok = r.status_code == 201 and "/" not in r.json()["filename"]
            if ok:
                d = c.get(f"/api/trials/{r.json()['id']}/content", headers=H["reviewer"])
                ok = d.status_code == 200 and "filename*=UTF-8''" in d.headers.get("content-disposition", "")
            items[8].check(ok, f"name {name!r} -> {r.status_code}")
        rebase()

        # 9. parameter sets
        for key, value, where in (("mB", -85, "parameters"), ("IBxz", 100, "parameters"), ("mB", "85", "parameters"),
                                  ("mB", "1e308%", "uncertainty"), ("IRyy", 0, "parameters")):
            doc = {"name": "bad", "parameters": dict(BENCHMARK)}
            if where == "parameters":
                doc["parameters"][key] = value
            else:
                doc["uncertainty"] = {key: value}
            r = c.post("/api/bicycles", json={"document": doc}, headers=H["designer"])
            items[9].check(r.status_code == 422 and key in (r.json().get("field") or ""), f"{key}={value!r} -> {r.status_code}")
        for literal in ("NaN", "Infinity"):
            text = json.dumps({"document": {"name": "n", "parameters": BENCHMARK}}).replace('"mB": 85.0', f'"mB": {literal}')
            r = c.post("/api/bicycles", content=text, headers={**H["designer"], "Content-Type": "application/json"})
            items[9].check(r.status_code == 422, f"mB={literal} -> {r.status_code}")
        settle()
        unusual = c.post("/api/bicycles", json={"document": {"name": "odd", "parameters": {**BENCHMARK, "c": 0.5}}},
                         headers=H["designer"])
        items[9].check(unusual.status_code == 201 and any(w["field"] == "parameters.c" for w in unusual.json().get("warnings", [])),
                       f"an unusual trail -> {unusual.status_code} without a warning")
        rebase()

        # 10. login: X-Forwarded-For is not believed; the lockout is per address
        for _ in range(5):
            c.post("/api/auth/login", json={"username": "victim", "password": "wrong-guess!"})
        r = c.post("/api/auth/login", json={"username": "victim", "password": PASSWORD}, headers={"X-Forwarded-For": "203.0.113.7"})
        items[10].check(r.status_code == 429, f"a forged X-Forwarded-For unlocked the address ({r.status_code})")
        with Client(base_url=served.url, timeout=30, transport=httpx.HTTPTransport(local_address="127.0.0.2")) as other:
            r = other.post("/api/auth/login", json={"username": "victim", "password": PASSWORD})
            items[10].check(r.status_code == 200, f"the victim, from another address, got {r.status_code}")
        c.cookies.clear()

        # 11. an analysis cannot name another trial
        settle()
        r = c.post(f"/api/trials/{trial_a['id']}/analyses", json={"params": {"trial_id": trial_b["id"]}}, headers=H["reviewer"])
        job_trial = (r.json().get("job") or {}).get("params", {}).get("trial_id") if r.status_code == 202 else None
        items[11].check(r.status_code == 422 or job_trial == trial_a["id"], f"params.trial_id -> {r.status_code}, job on trial {job_trial}")
        if r.status_code == 202 and job_trial == trial_a["id"]:
            rebase()  # the path won: a wanted analysis

        # 12. headers, user names, gain-table rows, cookies, docs
        for path in ("/", "/api/health", "/js/app.js", "/api/nope"):
            r = c.get(path)
            csp = r.headers.get("content-security-policy", "")
            script_src = next((p for p in csp.split(";") if p.strip().startswith("script-src")), "")
            items[12].check(r.headers.get("x-content-type-options") == "nosniff" and "frame-ancestors 'none'" in csp
                            and script_src and "unsafe-inline" not in script_src, f"headers of {path}")
        for name in ("ADMIN", "Viewer"):
            r = c.post("/api/users", json={"username": name, "password": "long-enough-pw", "role": "viewer"}, headers=H["admin"])
            items[12].check(r.status_code == 409, f"user {name} -> {r.status_code}")
        n = 257
        r = c.post("/api/gain-tables", json={"name": "long", "speeds": [1 + i / 100 for i in range(n)],
                                            "F_total": [[1, 2, 3, 4]] * n, "G": [[0.1, 0.2]] * n}, headers=H["designer"])
        items[12].check(r.status_code == 422, f"a {n}-row gain table -> {r.status_code}")
        login = Client(timeout=30).post(served.url + "/api/auth/login", json={"username": "designer", "password": PASSWORD})
        cookies = login.headers.get_list("set-cookie")
        items[12].check(bool(cookies) and all("secure" in x.lower() for x in cookies), "cookies without Secure")
        for path in ("/docs", "/openapi.json"):
            r = Client(timeout=30).get(served.url + path)
            items[12].check(r.status_code == 401, f"anonymous {path} -> {r.status_code}")

        settle()
        leftovers = {k: v for k, v in leftovers.items() if v}
        leftovers["temp files"] = served.temp_files() - temp_before

        # 6. (last: it kills the server) a job killed mid-run does not stay running
        if time.monotonic() < t_end - 60:
            job = c.post("/api/jobs", json={"kind": "match_sensitivity", "params": {"bicycle_id": bike["id"]}},
                         headers=H["designer"]).json()
            jid = job.get("id")
            deadline, seen = time.monotonic() + 20, "queued"
            while jid and time.monotonic() < deadline and seen == "queued":
                seen = c.get(f"/api/jobs/{jid}", headers=H["admin"]).json().get("status", "no answer")
                time.sleep(0.2)
            items[6].check(seen == "running", f"job {jid} was {seen}, not running, when the server was to be killed")
            served.kill9()
            served.start()
            status, deadline = "running", time.monotonic() + 45
            while jid and time.monotonic() < min(deadline, t_end):
                status = c.get(f"/api/jobs/{jid}", headers=H["admin"]).json().get("status", "no answer")
                if status != "running":
                    break
                time.sleep(1)
            items[6].check(jid is not None and status != "running", f"job {jid} still {status} after kill -9 and restart")
    finally:
        c.close()
        served.stop()
    for item in items.values():
        print(item.line())
    print("left behind by refused attempts: " + (", ".join(f"{k} {v:+d}" for k, v in leftovers.items()) or "nothing"))
    if keep:
        print(f"data and log kept in {root}")
    else:
        import shutil

        shutil.rmtree(root, ignore_errors=True)
    return 1 if any(i.wrong for i in items.values()) else 0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--keep", action="store_true", help="keep the data folder and the server log")
    sys.exit(run(parser.parse_args().keep))


if __name__ == "__main__":
    main()
