"""The HTTP half of ``scripts/stack-smoke.sh``: drive a running stack through its API as a lab would.

``python scripts/stack_smoke_api.py URL ADMIN PASSWORD BIKE_URL SCHEDULER DATA_DIR`` logs in,
uploads every thesis recording, stores the thesis bicycle, design and its gain table, pushes the
table to the simulated bike at ``BIKE_URL``, runs a diagnosis and a Sobol study, and checks that
the study ran on the scheduler ``SCHEDULER`` with its two workers and that every job ended
``succeeded``. Standard library only, so it runs wherever the service is installed. Exit 0 on
success; otherwise the first failure on one line.
"""

from __future__ import annotations

import json
import sys
import time
import urllib.error
import urllib.request
import uuid
from pathlib import Path
from typing import Any

from refbike.service.demo_data import THESIS_PLANT

#: impulse and sine trials the diagnosis uses (all 47 are uploaded; all 47 take minutes to diagnose)
DIAGNOSED = ["eigen_normal_sil6.5n2_10.8kph.log", "eigen_normal_sil6.5n2_16.2kph.log",
             "bode_normal_4mps_1.5Hz.log", "bode_mm_4mps_2.05Hz.log"]
#: a Sobol study small enough for a smoke test, still in batches over both workers
SOBOL = {"studies": ["sobol"], "sobol_n": 64, "num_resamples": 20, "batch_size": 100}
TIMEOUT_S = 900.0


class Api:
    def __init__(self, base: str) -> None:
        self.base, self.token = base.rstrip("/"), ""

    def call(self, method: str, path: str, body: Any = None, *, files: tuple[str, bytes] | None = None,
             headers: dict[str, str] | None = None, ok: tuple[int, ...] = (200, 201, 202)) -> Any:
        hdrs = dict(headers or {})
        data = None
        if self.token:
            hdrs["Authorization"] = f"Bearer {self.token}"
        if files is not None:
            boundary = uuid.uuid4().hex
            name, content = files
            data = (f"--{boundary}\r\nContent-Disposition: form-data; name=\"file\"; filename=\"{name}\"\r\n"
                    f"Content-Type: application/octet-stream\r\n\r\n").encode() + content + f"\r\n--{boundary}--\r\n".encode()
            hdrs["Content-Type"] = f"multipart/form-data; boundary={boundary}"
        elif body is not None:
            data = json.dumps(body).encode()
            hdrs["Content-Type"] = "application/json"
        req = urllib.request.Request(self.base + path, data=data, method=method, headers=hdrs)
        try:
            with urllib.request.urlopen(req, timeout=120) as r:
                status, text = r.status, r.read()
                cookie = r.headers.get("set-cookie")
        except urllib.error.HTTPError as exc:
            status, text, cookie = exc.code, exc.read(), None
        if status not in ok:
            raise SystemExit(f"stack-smoke: {method} {path} answered {status}: {text[:500].decode(errors='replace')}")
        self.cookie = cookie
        return json.loads(text) if text else None


def _wait_job(api: Api, job_id: int, what: str) -> dict[str, Any]:
    deadline = time.monotonic() + TIMEOUT_S
    while True:
        job = api.call("GET", f"/api/jobs/{job_id}")
        if job["status"] in ("succeeded", "failed", "cancelled"):
            if job["status"] != "succeeded":
                raise SystemExit(f"stack-smoke: {what} (job {job_id}) ended {job['status']}: {job.get('error')}")
            return job
        if time.monotonic() > deadline:
            raise SystemExit(f"stack-smoke: {what} (job {job_id}) still {job['status']} after {TIMEOUT_S:.0f} s")
        time.sleep(1.0)  # polling a background job


def _login(api: Api, user: str, password: str) -> None:
    req = urllib.request.Request(api.base + "/api/auth/login", method="POST", headers={"Content-Type": "application/json"},
                                 data=json.dumps({"username": user, "password": password}).encode())
    with urllib.request.urlopen(req, timeout=30) as r:
        csrf = json.load(r)["csrf_token"]
        cookie = r.headers["set-cookie"].split(";", 1)[0]
    token = api.call("POST", "/api/auth/tokens", {"name": "stack-smoke", "days": 1},
                     headers={"Cookie": cookie, "X-CSRF-Token": csrf})
    api.token = token["token"]


def main(argv: list[str]) -> int:
    base, user, password, bike_url, scheduler, data_dir = argv[1:7]
    api = Api(base)
    _login(api, user, password)
    t0 = time.monotonic()
    files = sorted(Path(data_dir).glob("*/*.log"))
    trials = {}
    for path in files:
        trials[path.name] = api.call("POST", "/api/trials", files=(path.name, path.read_bytes()))["id"]
    print(f"stack-smoke: uploaded {len(trials)} thesis recordings in {time.monotonic() - t0:.1f} s", flush=True)

    bike = api.call("POST", "/api/bicycles", {"document": THESIS_PLANT})
    design = api.call("POST", "/api/designs", {"name": "thesis", "bicycle_id": bike["id"], "changes": {"c": 0.0763},
                                               "dependent": ["IRyy", "IBxx", "IBxz", "IFyy", "zB"],
                                               "solve_at": "each_speed"})
    table = api.call("POST", "/api/gain-tables/from-design", {"name": "thesis table", "design_id": design["id"]})
    device = api.call("POST", "/api/devices", {"name": "simulated bike", "serial_url": bike_url})
    push = api.call("POST", f"/api/devices/{device['id']}/pushes",
                    {"gain_table_id": table["id"], "confirm_device": device["name"],
                     "confirm_table_hash": table["content_hash"][:12]})
    run = api.call("POST", "/api/diagnosis-runs", {"trial_ids": [trials[f] for f in DIAGNOSED], "design_id": design["id"]})
    study = api.call("POST", "/api/jobs", {"kind": "match_sensitivity",
                                           "params": {"bicycle_id": bike["id"], "options": SOBOL}})

    deadline = time.monotonic() + TIMEOUT_S
    while (p := api.call("GET", f"/api/pushes/{push['id']}"))["outcome"] == "pending":
        if time.monotonic() > deadline:
            raise SystemExit("stack-smoke: the push is still pending")
        time.sleep(0.5)  # polling the push
    if p["outcome"] != "succeeded":
        raise SystemExit(f"stack-smoke: the push to {bike_url} ended {p['outcome']}: {p.get('detail')}")
    print(f"stack-smoke: gain table {table['id']} pushed to the simulated bike at {bike_url}: {p['outcome']}", flush=True)

    diagnosis = _wait_job(api, run["job"]["id"], "the diagnosis")
    verdict = (diagnosis.get("result") or {}).get("verdict")
    print(f"stack-smoke: diagnosis of {len(DIAGNOSED)} trials succeeded (verdict {verdict!r})", flush=True)
    sobol = _wait_job(api, study["id"], "the Sobol study")
    cluster = sobol["result"]["cluster"]
    if cluster["local"] or cluster["workers"] != 2 or cluster["scheduler"] != scheduler:
        raise SystemExit(f"stack-smoke: the Sobol study did not run on {scheduler} with 2 workers: {cluster}")
    print(f"stack-smoke: Sobol study succeeded on {cluster['scheduler']} with {cluster['workers']} workers", flush=True)

    jobs = api.call("GET", "/api/jobs")
    bad = [(j["id"], j["kind"], j["status"]) for j in jobs if j["status"] != "succeeded"]
    if bad or not jobs:
        raise SystemExit(f"stack-smoke: jobs not succeeded: {bad}")
    print(f"stack-smoke: all {len(jobs)} jobs succeeded ({', '.join(sorted({j['kind'] for j in jobs}))}) "
          f"in {time.monotonic() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
