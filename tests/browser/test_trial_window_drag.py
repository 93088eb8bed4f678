"""Dragging a window's edge on the trial plot keeps the adjusted window (stored, refitted, still there
after a reload). Pixel coordinates come from the plot's own x axis; waits are on conditions."""

from __future__ import annotations

import pytest
from conftest import THESIS_DATA, csrf, get_json, login, shot, wait_ready

pytestmark = pytest.mark.browser

LOG = THESIS_DATA / "impulse" / "eigen_normal_sil6.5n2_12.6kph.log"
MOVE_ROWS = 300


def _edge_pixel(pg, t):
    """Page coordinates of time ``t`` on the trial plot's x axis, halfway down the plot area."""
    return pg.evaluate("""(t) => { const gd = document.getElementById('trial-series'), fl = gd._fullLayout, xa = fl.xaxis;
        const r = gd.querySelector('.main-svg').getBoundingClientRect();
        return { x: r.left + xa._offset + xa.l2p(t), y: r.top + fl._size.t + fl._size.h / 2 }; }""", t)


def _fitted(pg):
    return pg.evaluate("""() => document.getElementById('trial-series').data.filter((t) => t.meta && t.meta.fitted)
        .map((t) => ({ window: t.meta.window, y: Array.from(t.y) }))""")


def test_drag_a_window_edge_keeps_the_window(page, server):
    if not LOG.exists():
        pytest.skip(f"{LOG} is not present")
    login(page, server)
    r = page.request.post("/api/trials", headers={"X-CSRF-Token": csrf(page)},
                          multipart={"file": {"name": LOG.name, "mimeType": "text/plain", "buffer": LOG.read_bytes()}})
    assert r.status == 201, r.text()
    tid = r.json()["id"]
    assert get_json(page, f"/api/trials/{tid}/windows")["current"] is None

    page.goto(f"/#/trial?id={tid}")
    wait_ready(page, "trial")
    before = get_json(page, f"/api/plots/trials/{tid}/series")
    assert before["windows_from"] == "detected" and before["windows"]
    first = before["windows"][0]
    dt = 1 / before["sample_rate_hz"]
    fitted_before = _fitted(page)
    assert fitted_before[0]["window"] == [first["start"], first["stop"]]
    range_before = page.evaluate("() => document.getElementById('trial-series')._fullLayout.xaxis.range.slice()")

    # drag the stop edge of the first window MOVE_ROWS rows to the right
    page.locator("#trial-series").scroll_into_view_if_needed()
    start = _edge_pixel(page, first["stop"] * dt)
    end = _edge_pixel(page, (first["stop"] + MOVE_ROWS) * dt)
    page.mouse.move(start["x"], start["y"])
    assert page.evaluate("() => document.querySelector('#trial-series .nsewdrag').style.cursor") == "ew-resize"
    page.mouse.down()
    page.mouse.move((start["x"] + end["x"]) / 2, start["y"], steps=4)
    page.mouse.move(end["x"], end["y"], steps=4)
    page.mouse.up()
    page.wait_for_function("""() => document.getElementById('page').dataset.windowsFrom === 'stored'""")

    # stored through the API: the dragged edge moved (mouse events land on whole pixels: within two pixels'
    # worth of rows), the start and the other windows kept
    rows_per_px = MOVE_ROWS / (end["x"] - start["x"])
    kept = get_json(page, f"/api/trials/{tid}/windows")["current"]
    assert kept["created_by_name"] == server.username
    assert kept["windows"][0][0] == first["start"]
    assert kept["windows"][0][1] == pytest.approx(first["stop"] + MOVE_ROWS, abs=2 * rows_per_px + 1)
    assert kept["windows"][0][1] - first["stop"] > MOVE_ROWS / 2
    assert kept["windows"][1:] == [[w["start"], w["stop"]] for w in before["windows"][1:]]
    assert kept["originals"][0]["start"] == first["start"] and kept["originals"][0]["stop"] == first["stop"]
    # the drag was not a zoom
    assert page.evaluate("() => document.getElementById('trial-series')._fullLayout.xaxis.range.slice()") == pytest.approx(range_before)

    # the plotted fitted curve is the refit over the stored window
    after = get_json(page, f"/api/plots/trials/{tid}/series")
    assert after["windows_from"] == "stored" and after["windows"][0]["source"] == "manual"
    assert after["windows"][0]["original"] == {"start": first["start"], "stop": first["stop"], "source": first["source"]}
    fitted_after = _fitted(page)
    assert fitted_after[0]["window"] == kept["windows"][0]
    assert len(fitted_after[0]["y"]) == kept["windows"][0][1] - kept["windows"][0][0] != len(fitted_before[0]["y"])
    assert fitted_after[0]["y"] == pytest.approx(after["fitted"][0]["y"])
    shape = page.evaluate("() => { const s = document.getElementById('trial-series').layout.shapes[0]; return [s.x0, s.x1, s.line.color]; }")
    assert shape[:2] == pytest.approx([kept["windows"][0][0] * dt, kept["windows"][0][1] * dt])
    assert shape[2] == "#b3261e"  # drawn as adjusted by hand
    page.locator("#windows-kept", has_text=server.username).wait_for()
    shot(page, "14-trial-window-dragged")

    # a reload shows the kept window, not the detected one
    page.reload()
    wait_ready(page, "trial")
    assert page.evaluate("() => JSON.parse(document.getElementById('page').dataset.windows)[0]") == kept["windows"][0]
    assert page.locator("#win-0-stop").input_value() == str(kept["windows"][0][1])
    page.locator("#trial-windows td", has_text="manual").first.wait_for()
    assert _fitted(page)[0]["y"] == pytest.approx(after["fitted"][0]["y"])
    shot(page, "15-trial-window-kept-after-reload")

    # back to the detected windows: a new row, the adjustment stays in the history
    page.locator("#detected-windows").click()
    page.wait_for_function("""() => document.getElementById('page').dataset.windowsFrom === 'detected'""")
    hist = get_json(page, f"/api/trials/{tid}/windows")["history"]
    assert [h["windows"] for h in hist] == [kept["windows"], None]
