"""The Sensitivity page end to end: a small match_sensitivity study started from the keyboard,
its plotted bars compared with the job's result numbers, and a cancelled study.

Assertions read the plotly divs' ``data`` and compare them with ``GET /api/jobs/{id}``; waits
are on conditions, never sleeps.
"""

from __future__ import annotations

import math

import pytest
from conftest import login, shot, wait_ready

pytestmark = pytest.mark.browser

METRICS = ("eigenvalue_error", "bode_error")
SUMMARIES = ("slope", "error_20pct", "max_error")


def _close(a, b) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)


def _start(page, server, n: str) -> None:
    page.goto("/#/sensitivity")
    wait_ready(page, "sensitivity")
    page.get_by_label("Reference design").select_option(str(server.ids["design"]))
    page.get_by_label("Sobol base sample N").select_option(n)
    page.get_by_label("Eigenvalue tolerance (1/s)").fill("0.2")
    page.get_by_label("Bode tolerance (dB)").fill("1")
    page.locator("#sens-run").focus()
    page.keyboard.press("Enter")  # keyboard usable: the form submits from the focused button


def test_small_study_plots_the_job_numbers(page, server):
    login(page, server)
    _start(page, server, "32")
    page.wait_for_function("() => /sensitivity\\?job=\\d+/.test(location.hash)", timeout=120_000)
    wait_ready(page, "sensitivity")
    job_id = int(page.evaluate("() => location.hash.match(/job=(\\d+)/)[1]"))
    job = page.request.get(f"/api/jobs/{job_id}").json()
    assert job["status"] == "succeeded", job
    r = job["result"]
    assert r["sobol"]["n_base"] == 32 and r["setup"]["design"]["id"] == server.ids["design"]
    oat = {p["name"]: p for p in r["oat"]["parameters"]}
    page.wait_for_function("() => document.getElementById('sens-plot-bode_error')?.data?.length === 5")
    for metric in METRICS:
        traces = page.evaluate(f"() => document.getElementById('sens-plot-{metric}').data.map((t) => ({{meta: t.meta, x: t.x, y: t.y, err: t.error_x && t.error_x.array}}))")
        by = {t["meta"]["summary"]: t for t in traces}
        assert set(by) == {*SUMMARIES, "S1", "ST"}
        names = by["max_error"]["y"]
        assert sorted(names) == sorted(r["setup"]["names"])
        # ranked by the thesis's Figure 4-3 summary, largest first
        assert names == [e["name"] for e in r["oat"]["ranking_by"]["max_error"][metric]]
        for s in SUMMARIES:
            assert by[s]["y"] == names
            for n, x in zip(names, by[s]["x"]):
                assert _close(x, oat[n][metric][s]), (metric, s, n, x, oat[n][metric][s])
        sob = {p["name"]: p for p in r["sobol"][metric]["parameters"]}
        for idx in ("S1", "ST"):
            assert by[idx]["y"] == names
            for n, x, e in zip(names, by[idx]["x"], by[idx]["err"]):
                assert _close(x, sob[n][idx]) and _close(e, sob[n][f"{idx}_conf"]), (metric, idx, n)
        top = names[:5]
        assert "IHzz" in top, top
        assert "IHzz" in [p["name"] for p in r["sobol"][metric]["parameters"][:3]]
        assert "IHzz" in page.locator(f"#sens-top-{metric}").inner_text()
    rows = page.locator("#sens-precision tbody tr")
    assert rows.count() == len(r["setup"]["names"])
    assert rows.first.locator("td").first.inner_text().startswith(r["precision"]["parameters"][0]["name"])
    # nothing wider than the 1280 px viewport
    assert page.evaluate("() => document.documentElement.scrollWidth") <= 1280
    shot(page, "sensitivity-study")
    # every plotted number in one file (item 11 of issue 16)
    with page.expect_download() as info:
        page.locator("#sens-download").click()
    rows = [line.split(",") for line in open(info.value.path(), encoding="utf-8").read().splitlines()]
    assert rows[0][:2] == ["parameter", "quantity"] and len(rows) == 1 + len(r["setup"]["names"])
    col = rows[0].index("eigenvalue_error_max_error")
    got = {row[0]: row[col] for row in rows[1:]}
    for n in r["setup"]["names"]:
        want = oat[n]["eigenvalue_error"]["max_error"]
        assert (got[n] == "" and want is None) or float(got[n]) == pytest.approx(want), n
    # re-ranking by the Sobol total index redraws with that order
    page.get_by_label("Rank by").select_option("ST")
    want = [p["name"] for p in r["sobol"]["eigenvalue_error"]["parameters"]]
    page.wait_for_function("(w) => JSON.stringify(document.getElementById('sens-plot-eigenvalue_error').data[0].y) === JSON.stringify(w)", arg=want)


def test_cancel_a_study(page, server):
    login(page, server)
    _start(page, server, "2048")
    page.wait_for_function("() => !document.getElementById('sens-cancel').disabled")
    # progress in words with the time so far (item 7 of issue 16)
    page.wait_for_function("() => /study \\d+: .*(waiting for a free worker|so far)/.test(document.getElementById('sens-status').textContent)")
    page.get_by_role("button", name="Cancel").click()
    page.wait_for_function("() => /cancelled/.test(document.getElementById('sens-status').textContent)", timeout=120_000)
    assert not page.locator("#sens-run").is_disabled()
