"""Load benchmark of the eigenvalue endpoint of a stored design, at 1, 4 and 16 concurrent clients.

Starts uvicorn with 2 worker processes (``python -m refbike.service.server --workers 2``) on a free
loopback port against a fresh SQLite file, stores the thesis bicycle and its reference design, then
lets N clients call ``GET /api/designs/{id}/eigenvalues`` (101 speeds) in a closed loop, each
request on a fresh connection (so a waiting request goes to whichever worker is free), for a
bounded time and request count. The clients are non-blocking sockets on one ``selectors`` loop in
this process (a light load generator: it shares the two cores with the server it measures). Each
level runs ``--repeats`` interleaved trials and keeps the one least disturbed from outside: the CPU
share other processes took during the trial (hypervisor steal included; measured from /proc;
``steal_share`` is the steal part alone) plus ``stall_share``, the wall time a 2 ms sleeper process
overslept by more than 10 ms (the machine was frozen: this VM's host pauses it for tens of ms
several times a second, unseen by the guest's CPU accounting). Every trial's throughput, p99 and
stall share are reported beside the kept one.

Pass criteria (issue 3): at 16 clients the throughput is at least 1.8x that of one client, the p99
latency at most 10x the one-client median, and no request fails in any trial. Prints one JSON
document; exits 1 when a criterion fails.

    .venv/bin/python bench/bench_load.py [--seconds 3] [--repeats 4] [--max-requests 20000] [--speeds 0:10:101]
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import selectors
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _prepare(url: str) -> tuple[str, int]:
    """Migrate, add a user with a bearer token and the demo design; returns (token, design id)."""
    from refbike.service import auth
    from refbike.service.db import make_engine, make_sessionmaker
    from refbike.service.demo import load_demo_data
    from refbike.service.migrate import upgrade
    from refbike.service.settings import Settings

    upgrade(url)
    settings = Settings(database_url=url, argon2_memory_kib=1024, argon2_time_cost=1)
    engine = make_engine(url)
    with make_sessionmaker(engine)() as db:
        ids = load_demo_data(db)
        user = auth.create_user(db, settings, "bench", auth.random_password(), "viewer")
        token, _ = auth.create_api_token(db, user, "bench", 1)
        db.commit()
    engine.dispose()
    return token, ids["thesis_design"]


def _wait_ready(port: int, timeout: float = 30) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=2)
            conn.request("GET", "/api/health")
            if conn.getresponse().status == 200:
                return
        except OSError:
            time.sleep(0.1)
    raise RuntimeError("the server did not become ready")


def _busy_ticks() -> int:
    """CPU ticks spent (not idle) by the whole machine since boot (Linux /proc/stat)."""
    fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    return sum(fields) - fields[3] - (fields[4] if len(fields) > 4 else 0)


def _tree_ticks(root: int) -> int:
    """CPU ticks (user + system) of a process and its descendants, plus this process."""
    total, todo, seen = 0, [root, os.getpid()], set()
    while todo:
        pid = todo.pop()
        if pid in seen:
            continue
        seen.add(pid)
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
            parts = stat[stat.rindex(")") + 2:].split()
            total += int(parts[11]) + int(parts[12])
            for task in Path(f"/proc/{pid}/task").iterdir():
                todo.extend(int(c) for c in (task / "children").read_text().split())
        except (OSError, ValueError):
            continue
    return total


#: a sleeper that wakes every 2 ms and prints the intervals it overslept by more than 10 ms: the
#: machine (VM) froze or other work held both cores. Its wake-ups are nearly free, and a sleeper is
#: scheduled ahead of busy processes, so the server's own load hardly delays it.
_STALL_PROBE = """
import signal, sys, time
signal.signal(signal.SIGTERM, lambda *a: sys.exit(0))
last = time.perf_counter()
while True:
    time.sleep(0.002)
    now = time.perf_counter()
    if now - last > 0.012:
        print(last, now, flush=True)
    last = now
"""


def _stalls(text: str) -> list[tuple[float, float]]:
    return [(float(a), float(b)) for a, b in (line.split() for line in text.splitlines() if line.strip())]


def _stall_share(stalls: list[tuple[float, float]], t0: float, t1: float) -> float:
    """Fraction of [t0, t1] (perf_counter, shared by processes on Linux) the probe overslept."""
    lost = sum(max(0.0, min(b, t1) - max(a, t0)) for a, b in stalls)
    return lost / (t1 - t0) if t1 > t0 else 0.0


def _steal_ticks() -> int:
    """CPU ticks the hypervisor gave to other guests while this machine wanted them (``steal``)."""
    fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    return fields[7] if len(fields) > 7 else 0


class _Request:
    """One request in flight: its socket, when it started, what has arrived."""

    __slots__ = ("client", "sock", "t0", "data", "length", "body_at")

    def __init__(self, client: int, sock: socket.socket, t0: float) -> None:
        self.client, self.sock, self.t0 = client, sock, t0
        self.data, self.length, self.body_at = b"", -1, -1


def _run(port: int, path: str, token: str, clients: int, seconds: float, max_requests: int, server_pid: int = 0) -> dict:
    """``clients`` closed-loop clients for ``seconds`` (or ``max_requests``), each request on a fresh connection.

    The clients share one thread and one ``selectors`` loop (non-blocking sockets): no GIL
    hand-overs between client threads, so the load generator takes little CPU from the server
    it shares the two cores with, and a response is timed when it arrives, not when its thread
    next gets the interpreter. A request is timed from before ``connect`` to its last byte.
    """
    request = (f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nAuthorization: Bearer {token}\r\n"
               "\r\n").encode()
    address = ("127.0.0.1", port)
    latencies: list[float] = []
    errors = [0]
    budget = [max_requests]
    sel = selectors.DefaultSelector()
    perf = time.perf_counter

    def start(i: int) -> None:
        if budget[0] <= 0 or perf() >= stop_at:
            return
        budget[0] -= 1
        t0 = perf()
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            sock.connect(address)  # loopback: the kernel completes the handshake at once
            sock.setblocking(False)
            sock.send(request)  # ~200 bytes into an empty send buffer
        except OSError:
            sock.close()
            finish(_Request(i, sock, t0), ok=False)
            return
        sel.register(sock, selectors.EVENT_READ, _Request(i, sock, t0))

    def finish(req: _Request, ok: bool) -> None:
        latencies.append(perf() - req.t0)
        if not ok:
            errors[0] += 1
        start(req.client)

    def readable(req: _Request) -> None:
        try:
            chunk = req.sock.recv(262144)
        except BlockingIOError:
            return
        except OSError:
            chunk = b""
        if chunk:
            req.data += chunk
            if req.length < 0:
                head_end = req.data.find(b"\r\n\r\n")
                if head_end < 0:
                    return
                req.body_at = head_end + 4
                req.length = 0
                for line in req.data[:head_end].split(b"\r\n")[1:]:
                    name, _, value = line.partition(b":")
                    if name.strip().lower() == b"content-length":
                        req.length = int(value)
            if len(req.data) - req.body_at < req.length:
                return
        sel.unregister(req.sock)
        req.sock.close()
        body = req.data[req.body_at:] if req.body_at >= 0 else b""
        ok = (bool(chunk) and req.data.startswith(b"HTTP/1.1 200 ") and body.startswith(b'{"speeds"')
              and body.rstrip().endswith(b"}"))
        finish(req, ok)

    busy0, steal0, own0 = _busy_ticks(), _steal_ticks(), _tree_ticks(server_pid) if server_pid else 0
    t_start = perf()
    stop_at = t_start + seconds
    for i in range(clients):
        start(i)
    while sel.get_map():
        events = sel.select(timeout=1.0)
        for key, _ in events:
            readable(key.data)
        now = perf()
        for key in list(sel.get_map().values()):  # a request without an answer in 30 s is an error
            req = key.data
            if now - req.t0 > 30:
                sel.unregister(req.sock)
                req.sock.close()
                finish(req, ok=False)
    elapsed = perf() - t_start
    busy1, steal1, own1 = _busy_ticks(), _steal_ticks(), _tree_ticks(server_pid) if server_pid else 0
    sel.close()
    hz = os.sysconf("SC_CLK_TCK")
    capacity = hz * elapsed * (os.cpu_count() or 1)
    foreign = max(0.0, ((busy1 - busy0) - (own1 - own0)) / capacity)
    flat = sorted(latencies)
    n = len(flat)
    return {"clients": clients, "requests": n, "errors": errors[0], "seconds": elapsed,
            "throughput_rps": n / elapsed if elapsed else 0.0,
            "median_ms": 1000 * statistics.median(flat) if flat else None,
            "p90_ms": 1000 * flat[min(n - 1, int(0.90 * n))] if flat else None,
            "p99_ms": 1000 * flat[min(n - 1, int(0.99 * n))] if flat else None,
            "max_ms": 1000 * flat[-1] if flat else None,
            "other_processes_cpu_share": foreign, "steal_share": (steal1 - steal0) / capacity,
            "window": (t_start, t_start + elapsed)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="duration of each trial (default 3 s)")
    parser.add_argument("--repeats", type=int, default=4,
                        help="trials per level; the one least disturbed from outside (other processes' CPU, machine stalls) is kept")
    parser.add_argument("--max-requests", type=int, default=20000, help="request cap per level")
    parser.add_argument("--speeds", default="0:10:101", help="speed grid of the request (START:STOP:N)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--client-nice", type=int, default=0, help="niceness to add to the client process (default 0)")
    args = parser.parse_args()
    import gc

    gc.disable()  # no collector pauses in the measuring process (it allocates little and cyclically nothing)
    with tempfile.TemporaryDirectory(prefix="refbike-bench-") as tmp:
        url = f"sqlite:///{Path(tmp) / 'bench.db'}"
        token, design_id = _prepare(url)
        port = _free_port()
        env = {**os.environ, "DATABASE_URL": url, "REFBIKE_JOBS_IN_PROCESS": "false", "REFBIKE_LOG_LEVEL": "warning"}
        # uvicorn with N workers on one socket (refbike.service.server binds it so TCP_NODELAY applies)
        server = subprocess.Popen([sys.executable, "-m", "refbike.service.server", "--host", "127.0.0.1", "--port", str(port),
                                   "--workers", str(args.workers), "--log-level", "warning", "--no-access-log"], env=env, cwd=ROOT)
        try:
            _wait_ready(port)
            if args.client_nice:
                os.nice(args.client_nice)  # the load generator yields the cores to the server it measures
            path = f"/api/designs/{design_id}/eigenvalues?speeds={args.speeds}"
            _run(port, path, token, 16, 1.0, 2000)  # warm both workers up
            probe = subprocess.Popen([sys.executable, "-c", _STALL_PROBE], stdout=subprocess.PIPE, text=True)
            trials = {n: [] for n in (1, 4, 16)}
            try:
                for _ in range(max(1, args.repeats)):  # interleaved, so a burst of outside load hits every level alike
                    for n in trials:
                        trials[n].append(_run(port, path, token, n, args.seconds, args.max_requests, server.pid))
            finally:
                probe.terminate()
                stalls = _stalls(probe.communicate(timeout=15)[0])
            for runs in trials.values():
                for r in runs:
                    r["stall_share"] = _stall_share(stalls, *r.pop("window"))
            # keep the trial least disturbed from outside: CPU taken by other processes (hypervisor
            # steal included) plus wall time the machine was frozen (the VM's host pauses it for
            # tens of ms at a time without the guest counting it as steal)
            levels = [min(runs, key=lambda r: r["other_processes_cpu_share"] + r["stall_share"]) for runs in trials.values()]
            for level, runs in zip(levels, trials.values()):
                level["trials_rps"] = [round(r["throughput_rps"], 1) for r in runs]
                level["trials_p99_ms"] = [round(r["p99_ms"], 1) for r in runs]
                level["trials_stall_share"] = [round(r["stall_share"], 3) for r in runs]
                level["errors_all_trials"] = sum(r["errors"] for r in runs)
        finally:
            server.terminate()
            server.wait(timeout=15)
    one, sixteen = levels[0], levels[-1]
    ratio = sixteen["throughput_rps"] / one["throughput_rps"]
    p99_over_median = sixteen["p99_ms"] / one["median_ms"]
    checks = {"throughput_16_over_1 >= 1.8": ratio >= 1.8, "p99_16 <= 10 x median_1": p99_over_median <= 10,
              "zero errors": all(lv["errors_all_trials"] == 0 for lv in levels)}
    report = {"endpoint": "GET /api/designs/{id}/eigenvalues", "speeds": args.speeds, "workers": args.workers,
              "cpus": os.cpu_count(), "levels": levels, "throughput_ratio_16_over_1": ratio,
              "p99_16_over_median_1": p99_over_median, "checks": checks, "passed": all(checks.values()),
              "max_other_processes_cpu_share": max(lv["other_processes_cpu_share"] for lv in levels),
              "max_stall_share": max(lv["stall_share"] for lv in levels)}
    if report["max_other_processes_cpu_share"] > 0.1:
        report["warning"] = "other processes took over 10 % of the CPU during a kept trial: the figures understate the service"
    if report["max_stall_share"] > 0.01:
        report.setdefault("warning", "the machine froze for over 1 % of a kept trial (see stall_share): its p99 is the host's")
    print(json.dumps(report, indent=1))
    return 0 if report["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
