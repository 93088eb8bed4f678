"""Browser tests: the real service on a free port, Debian's Chromium driven by Playwright.

Skipped (with the reason) only when /usr/bin/chromium or the playwright package is missing.
Screenshots of every page go to ``test-artifacts/`` (gitignored).
"""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

PROJECT_ROOT = Path(__file__).resolve().parents[2]
THESIS_DATA = PROJECT_ROOT.parent / "shared" / "data" / "sbw-thesis-2024"
ARTIFACTS = PROJECT_ROOT / "test-artifacts"
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]

try:
    import playwright.sync_api as _pw
except ImportError:  # pragma: no cover - depends on the machine
    _pw = None


def pytest_collection_modifyitems(config, items):
    reason = None
    if _pw is None:
        reason = "playwright is not installed (pip install playwright==1.65.2; never `playwright install`)"
    elif not CHROMIUM.exists():
        reason = f"{CHROMIUM} is missing (apt-get install -y chromium)"
    if reason:
        for item in items:
            if "browser" in item.keywords:
                item.add_marker(pytest.mark.skip(reason=reason))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    def __init__(self, url: str, username: str, password: str, ids: dict[str, int], log: Path):
        self.url, self.username, self.password, self.ids, self.log = url, username, password, ids, log


@pytest.fixture(scope="session")
def server(tmp_path_factory) -> Server:
    """``refbike serve --demo`` in a subprocess with a temp data dir; stopped at the end of the session."""
    tmp = tmp_path_factory.mktemp("refbike-ui")
    port = _free_port()
    log = tmp / "server.log"
    env = {**os.environ, "REFBIKE_DATA_DIR": str(tmp / "data"), "REFBIKE_DEVICE_ALLOW_LOOP": "true"}  # the tests register loop:// devices
    env.pop("DATABASE_URL", None)
    exe = Path(sys.executable).parent / "refbike"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "refbike.cli"]
    with open(log, "wb") as out:
        proc = subprocess.Popen(cmd + ["serve", "--demo", "--host", "127.0.0.1", "--port", str(port), "--data-dir", str(tmp / "data")],
                                stdout=out, stderr=subprocess.STDOUT, env=env, cwd=PROJECT_ROOT)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    try:
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"refbike serve exited with {proc.returncode}:\n{log.read_text()}")
            try:
                with urllib.request.urlopen(url + "/api/health", timeout=2) as r:
                    if json.load(r).get("status") == "ok":
                        break
            except OSError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError(f"refbike serve not ready after 60 s:\n{log.read_text()}")
            time.sleep(0.1)  # readiness polling, not an assertion
        text = log.read_text()
        m = re.search(r"user '([^']+)', password '([^']+)'", text)
        d = re.search(r"bicycles (\d+) \(benchmark\) and (\d+) \(thesis\), design (\d+)", text)
        assert m and d, f"no demo credentials in the server output:\n{text}"
        yield Server(url, m.group(1), m.group(2),
                     {"benchmark": int(d.group(1)), "thesis": int(d.group(2)), "design": int(d.group(3))}, log)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture(scope="session")
def browser():
    with _pw.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture()
def page(browser, server):
    """A fresh context (own cookies) at 1280 x 800, with console errors collected."""
    context = browser.new_context(viewport={"width": 1280, "height": 800}, base_url=server.url)
    context.set_default_timeout(20_000)
    pg = context.new_page()
    pg.errors = []
    pg.on("pageerror", lambda exc: pg.errors.append(str(exc)))
    yield pg
    context.close()
    assert not pg.errors, f"JavaScript errors on the page: {pg.errors}"


def csrf(pg) -> str:
    """The session's CSRF token (the cookie the pages echo in ``X-CSRF-Token``)."""
    return next(c["value"] for c in pg.context.cookies() if c["name"] == "refbike_csrf")


def get_json(pg, path: str):
    """GET ``path`` as the page's user; fails the test with the status and body unless it is 2xx."""
    r = pg.request.get(path)
    assert r.ok, f"GET {path}: {r.status} {r.text()}"
    return r.json()


def login(pg, server) -> None:
    pg.goto("/#/login")
    pg.get_by_label("User name").fill(server.username)
    pg.get_by_label("Password").fill(server.password)
    pg.get_by_role("button", name="Log in").click()
    pg.wait_for_selector("#logout")


def wait_ready(pg, name: str) -> None:
    pg.wait_for_selector(f'#page[data-ready="{name}"]')


def shot(pg, name: str) -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    pg.screenshot(path=str(path), full_page=True)
    return path
