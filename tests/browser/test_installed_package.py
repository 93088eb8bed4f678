"""The package built as a wheel and installed non-editable (as the Dockerfile does) serves its UI,
its migrations and an offline ``/docs``: Chromium sees Swagger UI list the routes, and no request
leaves the machine."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from conftest import PROJECT_ROOT, _free_port

# slow, and its two tests on one worker: they share the built wheel and its server
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("installed-package")]


class Installed:
    def __init__(self, url: str, site: Path, env: dict[str, str]) -> None:
        self.url, self.site, self.env = url, site, env


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Installed:
    tmp = tmp_path_factory.mktemp("installed")
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run(pip + ["wheel", "--no-deps", "-w", str(tmp / "wheel"), str(PROJECT_ROOT)], check=True,
                   capture_output=True, timeout=600)
    wheel = next((tmp / "wheel").glob("refbike-*.whl"))
    site = tmp / "site"
    subprocess.run(pip + ["install", "--no-deps", "--target", str(site), str(wheel)], check=True, capture_output=True,
                   timeout=300)
    env = {k: v for k, v in os.environ.items() if k != "DATABASE_URL"}
    # /docs is behind the login unless docs_public: this test looks at it anonymously
    env.update(PYTHONPATH=str(site), REFBIKE_DATA_DIR=str(tmp / "data"), REFBIKE_DOCS_PUBLIC="true")
    port = _free_port()
    log = tmp / "server.log"
    with open(log, "wb") as out:  # from a folder outside the checkout, so nothing is found beside it
        proc = subprocess.Popen([sys.executable, "-m", "refbike.cli", "serve", "--host", "127.0.0.1", "--port", str(port)],
                                stdout=out, stderr=subprocess.STDOUT, env=env, cwd=tmp)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 90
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
                raise RuntimeError(f"refbike serve not ready after 90 s:\n{log.read_text()}")
            time.sleep(0.2)  # readiness polling
        yield Installed(url, site, env)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()


def _get(url: str) -> tuple[int, str, bytes]:
    with urllib.request.urlopen(url, timeout=10) as r:
        return r.status, r.headers.get("content-type", ""), r.read()


def test_the_installed_package_serves_the_ui_the_docs_and_its_migrations(installed: Installed) -> None:
    where = subprocess.run([sys.executable, "-c", "import refbike, device_bridge; print(refbike.__file__); "
                            "print(device_bridge.__file__)"], env=installed.env, cwd=installed.site.parent,
                           capture_output=True, text=True, check=True).stdout.split()
    assert all(Path(p).is_relative_to(installed.site) for p in where), where  # not the checkout
    shipped = {p.relative_to(installed.site / "refbike" / "frontend") for p in (installed.site / "refbike" / "frontend").rglob("*") if p.is_file()}
    source = {p.relative_to(PROJECT_ROOT / "frontend") for p in (PROJECT_ROOT / "frontend").rglob("*") if p.is_file()}
    assert source <= shipped, f"not in the wheel: {sorted(map(str, source - shipped))}"
    for path, kind in [("/", "text/html"), ("/js/app.js", "javascript"), ("/vendor/plotly.min.js", "javascript"),
                       ("/docs", "text/html"), ("/docs-assets/swagger-ui-bundle.js", "javascript"),
                       ("/docs-assets/swagger-ui.css", "text/css"), ("/openapi.json", "application/json")]:
        status, ctype, body = _get(installed.url + path)
        assert status == 200 and kind in ctype and len(body) > 100, (path, status, ctype)
    assert b"/docs-assets/swagger-ui-bundle.js" in _get(installed.url + "/docs")[2]
    heads = subprocess.run([sys.executable, "-m", "alembic", "-c", str(PROJECT_ROOT / "alembic.ini"), "heads"],
                           env=installed.env, cwd=installed.site.parent, capture_output=True, text=True, check=True)
    assert "(head)" in heads.stdout


@pytest.mark.browser
def test_swagger_ui_lists_the_routes_without_leaving_the_machine(installed: Installed, browser) -> None:
    routes = json.loads(_get(installed.url + "/openapi.json")[2])["paths"]
    requests: list[str] = []
    errors: list[str] = []
    context = browser.new_context()
    try:
        page = context.new_page()
        page.on("request", lambda req: requests.append(req.url))
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        page.goto(installed.url + "/docs")
        page.wait_for_selector(".opblock", timeout=30_000)
        shown = set(page.locator(".opblock-summary-path").evaluate_all("els => els.map(e => e.dataset.path)"))
    finally:
        context.close()
    assert shown == set(routes) and len(shown) > 20
    assert not errors, errors
    outside = [u for u in requests if not u.startswith(installed.url + "/")]
    assert not outside, f"requests that left the machine: {outside}"
