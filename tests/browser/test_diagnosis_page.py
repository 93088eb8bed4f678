"""The diagnosis page: run a diagnosis on real trials and see the fit improve against both models.

The plotted points and lines must be the report's numbers (read from the plotly divs' ``data``).
"""

from __future__ import annotations

import pytest
from conftest import THESIS_DATA, login, shot

pytestmark = pytest.mark.browser

# files no other browser test uploads (an upload of the same bytes is refused as a duplicate)
FILES = ["eigen_normal_sil6.5n2_10.8kph.log", "eigen_normal_sil6.5n2_16.2kph.log",
         "eigen_mm_sil6.5n2_10.8kph.log", "eigen_mm_sil6.5n2_16.2kph.log"]
SINES = ["bode_normal_4mps_1.5Hz.log", "bode_mm_4mps_2.05Hz.log"]


def _traces(pg, div):
    return pg.evaluate("""(div) => document.getElementById(div).data.map((t) => ({ meta: t.meta || {},
        x: Array.from(t.x), y: Array.from(t.y) }))""", div)


@pytest.mark.slow
@pytest.mark.skipif(not (THESIS_DATA / "impulse").exists(), reason=f"{THESIS_DATA} is not present")
def test_diagnosis_shows_trials_against_nominal_and_best(page, server):
    login(page, server)
    page.goto("/#/trials")
    page.wait_for_selector('#page[data-ready="trials"]')
    page.set_input_files("#trial-file", [str(THESIS_DATA / "impulse" / f) for f in FILES]
                         + [str(THESIS_DATA / "sine-4mps" / f) for f in SINES])
    page.get_by_role("button", name="Upload").click()
    for f in FILES + SINES:
        page.locator("#upload-messages .ok", has_text=f).wait_for()
    trials = {t["filename"]: t["id"] for t in page.request.get("/api/trials").json()}

    page.goto("/#/diagnosis")
    page.wait_for_selector('#page[data-ready="diagnosis"]')
    page.locator("#diag-design").select_option(str(server.ids["design"]))
    for box in page.locator("input[id^=diag-trial-]").all():
        box.uncheck()
    for f in FILES + SINES:
        page.locator(f"#diag-trial-{trials[f]}").check()
    page.get_by_role("button", name="Diagnose").click()
    # the page goes to the new run when it is done (an earlier run's report may be showing meanwhile)
    page.wait_for_function("() => /[?&]run=\\d+/.test(location.hash)", timeout=300_000)
    page.wait_for_function("() => document.getElementById('diag-cmp-sigma')?.data?.length > 0", timeout=60_000)
    shot(page, "14-diagnosis-report")

    run_id = int(page.evaluate("() => new URLSearchParams(location.hash.split('?')[1]).get('run')"))
    report = page.request.get(f"/api/diagnosis-runs/{run_id}").json()["job"]["result"]
    weave = report["comparison"]["weave"]
    assert {w["controller"] for w in weave} == {"sil", "mm"} and {w["speed_mps"] for w in weave} == {3.0, 4.5}
    traces = _traces(page, "diag-cmp-sigma")
    for ctl in ("sil", "mm"):
        rows = [w for w in weave if w["controller"] == ctl]
        for series, value in (("measured", lambda w: w["sigma"]), ("nominal", lambda w: w["nominal"]["sigma"]),
                              ("best", lambda w: w["best"]["sigma"])):
            (t,) = [t for t in traces if t["meta"] == {"series": series, "controller": ctl}]
            assert t["x"] == pytest.approx([w["speed_mps"] for w in rows])
            assert t["y"] == pytest.approx([value(w) for w in rows])
    # the best explanation is closer to the trials than the nominal model, and the page says so
    assert report["fit"]["best"]["weave_sil"] < report["fit"]["nominal"]["weave_sil"]
    assert page.locator("#diag-ranking li").count() == len(report["ranking"])
    # Bode gains and phases: the plotted points and lines are the report's
    bode = report["comparison"]["bode"]
    assert {b["controller"] for b in bode} == {"sil", "mm"}
    for div, key in (("diag-cmp-bode", "lean_rate_db"), ("diag-cmp-phase", "lean_rate_deg"), ("diag-cmp-phase", "fork_angle_deg")):
        traces = _traces(page, div)
        for ctl in ("sil", "mm"):
            rows = [b for b in bode if b["controller"] == ctl]
            for series, value in (("measured", lambda b: b[key]), ("nominal", lambda b: b["nominal"][key]),
                                  ("best", lambda b: b["best"][key])):
                (t,) = [t for t in traces if t["meta"] == {"series": series, "controller": ctl, "output": key}]
                assert t["y"] == pytest.approx([value(b) for b in rows]), (div, key, ctl, series)
    # held-out checks: one line per check the report made (two impulse speeds: none possible)
    checks = [k for k in ("error_held_out", "each_speed", "each_frequency_band") if k in report["held_out"]]
    assert page.locator("#diag-held-out li").count() == len(checks)
    if not checks:
        assert "Too few conditions" in page.locator("#diag-held-out").inner_text()
