"""The browser UI end to end: log in, edit a parameter, design a reference, upload a recording, review it.

Assertions read the numbers behind the plots (the plotly divs' ``data``) and compare them with
the API; waits are on conditions, never sleeps.
"""

from __future__ import annotations

import math

import pytest

from conftest import THESIS_DATA, login, shot, wait_ready

pytestmark = pytest.mark.browser


def _api(pg, path):
    r = pg.request.get(path)
    assert r.ok, f"GET {path}: {r.status} {r.text()}"
    return r.json()


def test_login_edit_parameter_history_and_diff(page, server):
    page.goto("/")
    page.wait_for_selector("#login-username")
    shot(page, "01-login")
    page.get_by_label("User name").fill(server.username)
    page.get_by_label("Password").fill("wrong password")
    page.get_by_role("button", name="Log in").click()
    page.get_by_role("alert").filter(has_text="wrong password").wait_for()
    login(page, server)
    wait_ready(page, "bicycles")
    shot(page, "02-bicycles")

    bike = server.ids["thesis"]
    before = _api(page, f"/api/bicycles/{bike}")["current"]
    page.goto(f"/#/bicycle?id={bike}")
    wait_ready(page, "bicycle")
    lam = page.locator("#param-lam")
    shown = float(lam.input_value())
    assert shown == pytest.approx(math.degrees(before["document"]["parameters"]["lam"]), abs=1e-5)
    assert page.locator("#unit-lam").inner_text() == "deg"
    assert page.locator('#bicycle-eig .main-svg').count() > 0

    page.get_by_label("c", exact=True).fill("0.079")
    page.get_by_label("Message").fill("trail re-measured")
    page.get_by_role("button", name="Save as new revision").click()
    page.locator("h1 .badge", has_text=f"version {before['version'] + 1}").wait_for()

    after = _api(page, f"/api/bicycles/{bike}")["current"]
    assert after["document"]["parameters"]["c"] == 0.079
    # the rounded degrees on screen were not written back: every other value is bit-identical
    for k, v in before["document"]["parameters"].items():
        if k != "c":
            assert after["document"]["parameters"][k] == v, k
    assert after["document"]["uncertainty"] == before["document"]["uncertainty"]

    page.locator(f'button[data-diff="{after["version"]}"]').click()
    diff = page.locator("#diff")
    diff.get_by_text("0.079").wait_for()
    rows = diff.locator("tbody tr")
    assert rows.count() == 1 and "c" in rows.first.inner_text() and "0.0803" in rows.first.inner_text()
    shot(page, "03-bicycle-edit-diff")

    # an invalid edit is refused with the field named and the input marked
    page.get_by_label("mB", exact=True).fill("-3000")
    page.get_by_role("button", name="Save as new revision").click()
    page.get_by_role("alert").filter(has_text="mB").wait_for()
    assert "invalid" in page.locator("#param-mB").get_attribute("class")
    assert _api(page, f"/api/bicycles/{bike}")["head_version"] == after["version"]
