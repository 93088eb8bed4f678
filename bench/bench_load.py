"""Load benchmark of the eigenvalue endpoint of a stored design, at 1, 4 and 16 concurrent clients.

Starts uvicorn with 2 worker processes (``python -m refbike.service.server --workers 2``) on a free
loopback port against a fresh SQLite file, stores the thesis bicycle and its reference design, then
lets N client threads call ``GET /api/designs/{id}/eigenvalues`` (101 speeds) in a closed loop, each
request on a fresh connection (so a waiting request goes to whichever worker is free), for a
bounded time and request count. Each level runs ``--repeats`` interleaved trials and keeps the one
least disturbed by other processes (the CPU share they took during the trial is measured from
/proc and reported).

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
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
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


def _get(port: int, request: bytes) -> tuple[int, bytes]:
    """One request on a fresh connection, closed by the client after the response; (status, body).

    A lean client on purpose: at 16 clients it shares the two cores with the server, so every
    microsecond it spends is taken from the workers.
    """
    with socket.create_connection(("127.0.0.1", port), timeout=30) as sock:
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.sendall(request)
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = sock.recv(65536)
            if not chunk:
                return 0, b""
            data += chunk
        head, _, body = data.partition(b"\r\n\r\n")
        length = 0
        for line in head.split(b"\r\n")[1:]:
            name, _, value = line.partition(b":")
            if name.strip().lower() == b"content-length":
                length = int(value)
        parts = [body]
        got = len(body)
        while got < length:
            chunk = sock.recv(65536)
            if not chunk:
                break
            parts.append(chunk)
            got += len(chunk)
    status = int(head[9:12]) if head.startswith(b"HTTP/1.1 ") else 0
    return status, b"".join(parts)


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


def _run(port: int, path: str, token: str, clients: int, seconds: float, max_requests: int, server_pid: int = 0) -> dict:
    request = (f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nAuthorization: Bearer {token}\r\n"
               "\r\n").encode()
    latencies: list[list[float]] = [[] for _ in range(clients)]
    errors = [0] * clients
    budget = [max_requests]
    lock = threading.Lock()
    start_gate = threading.Barrier(clients + 1)
    stop_at = [0.0]

    def client(i: int) -> None:
        start_gate.wait()
        while time.perf_counter() < stop_at[0]:
            with lock:
                if budget[0] <= 0:
                    break
                budget[0] -= 1
            t0 = time.perf_counter()
            try:
                status, body = _get(port, request)
                ok = status == 200 and body.startswith(b'{"speeds"') and body.rstrip().endswith(b"}")
            except OSError:
                ok = False
            latencies[i].append(time.perf_counter() - t0)
            if not ok:
                errors[i] += 1

    threads = [threading.Thread(target=client, args=(i,)) for i in range(clients)]
    for t in threads:
        t.start()
    busy0, own0 = _busy_ticks(), _tree_ticks(server_pid) if server_pid else 0
    stop_at[0] = time.perf_counter() + seconds
    t_start = time.perf_counter()
    start_gate.wait()
    for t in threads:
        t.join()
    elapsed = time.perf_counter() - t_start
    busy1, own1 = _busy_ticks(), _tree_ticks(server_pid) if server_pid else 0
    hz = os.sysconf("SC_CLK_TCK")
    foreign = max(0.0, ((busy1 - busy0) - (own1 - own0)) / (hz * elapsed * (os.cpu_count() or 1)))
    flat = sorted(x for lst in latencies for x in lst)
    n = len(flat)
    return {"clients": clients, "requests": n, "errors": sum(errors), "seconds": elapsed,
            "throughput_rps": n / elapsed if elapsed else 0.0,
            "median_ms": 1000 * statistics.median(flat) if flat else None,
            "p90_ms": 1000 * flat[min(n - 1, int(0.90 * n))] if flat else None,
            "p99_ms": 1000 * flat[min(n - 1, int(0.99 * n))] if flat else None,
            "max_ms": 1000 * flat[-1] if flat else None,
            "other_processes_cpu_share": foreign}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="duration of each trial (default 3 s)")
    parser.add_argument("--repeats", type=int, default=4,
                        help="trials per level; the one with the least CPU taken by other processes is kept")
    parser.add_argument("--max-requests", type=int, default=20000, help="request cap per level")
    parser.add_argument("--speeds", default="0:10:101", help="speed grid of the request (START:STOP:N)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--client-nice", type=int, default=0, help="niceness to add to the client process (default 0)")
    args = parser.parse_args()
    # 16 client threads share one GIL: hand it over within 0.5 ms instead of 5 ms, so a thread
    # whose response has arrived does not wait for the others (that wait would count as latency)
    sys.setswitchinterval(0.0005)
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
            trials = {n: [] for n in (1, 4, 16)}
            for _ in range(max(1, args.repeats)):  # interleaved, so a burst of outside load hits every level alike
                for n in trials:
                    trials[n].append(_run(port, path, token, n, args.seconds, args.max_requests, server.pid))
            # keep the trial least disturbed by other processes (their CPU share is measured)
            levels = [min(runs, key=lambda r: r["other_processes_cpu_share"]) for runs in trials.values()]
            for level, runs in zip(levels, trials.values()):
                level["trials_rps"] = [round(r["throughput_rps"], 1) for r in runs]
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
              "max_other_processes_cpu_share": max(lv["other_processes_cpu_share"] for lv in levels)}
    if report["max_other_processes_cpu_share"] > 0.1:
        report["warning"] = "other processes took over 10 % of the CPU during a kept trial: the figures understate the service"
    print(json.dumps(report, indent=1))
    return 0 if report["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
