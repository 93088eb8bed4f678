"""The browser UI end to end: log in, edit a parameter, design a reference, upload a recording, review it.

Assertions read the numbers behind the plots (the plotly divs' ``data``) and compare them with
the API; waits are on conditions, never sleeps.
"""

from __future__ import annotations

import csv
import io
import math
import re
from pathlib import Path

import pytest
from conftest import THESIS_DATA, csrf, get_json, login, shot, wait_ready

pytestmark = pytest.mark.browser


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
    before = get_json(page, f"/api/bicycles/{bike}")["current"]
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

    after = get_json(page, f"/api/bicycles/{bike}")["current"]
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
    assert get_json(page, f"/api/bicycles/{bike}")["head_version"] == after["version"]

    # an unusual value is saved, and the save's warning stays beside its field (issue 16, item 3)
    page.reload()
    wait_ready(page, "bicycle")
    page.get_by_label("c", exact=True).fill("0.35")
    page.get_by_label("Message").fill("trail with a long fork")
    page.get_by_role("button", name="Save as new revision").click()
    page.locator("h1 .badge", has_text=f"version {after['version'] + 1}").wait_for()
    note = page.locator('#check-c [data-saved="parameters.c"]')
    note.wait_for()
    assert "trails are usually" in note.inner_text() and "warned" in page.locator("#param-c").get_attribute("class")
    # the thesis bicycle is shared by the later page tests: bring its measured trail back as a new revision
    head = get_json(page, f"/api/bicycles/{bike}")["head_version"]
    r = page.request.post(f"/api/bicycles/{bike}/restore", headers={"X-CSRF-Token": csrf(page)},
                          data={"version": before["version"], "base_version": head, "message": "test: measured trail back"})
    assert r.ok, r.text()
    assert get_json(page, f"/api/bicycles/{bike}")["current"]["document"]["parameters"] == before["document"]["parameters"]


def _trace(pg, div, **meta):
    """The first trace of plot ``div`` whose ``meta`` has these items, as {x, y}."""
    return pg.evaluate(
        """([div, meta]) => { const t = document.getElementById(div).data.find((t) => t.meta &&
             Object.entries(meta).every(([k, v]) => t.meta[k] === v)); return t ? { x: Array.from(t.x), y: Array.from(t.y) } : null; }""",
        [div, meta])


def test_designer_plots_change_with_the_values(page, server):
    login(page, server)
    page.goto(f"/#/designer?bicycle={server.ids['thesis']}")
    page.wait_for_function("() => document.getElementById('designer-eig')?.data?.length > 0")
    shot(page, "04-designer")
    # the thesis Table 3-1 reference, solved at 5 m/s, is the default
    preview = page.request.post("/api/plots/design-preview", headers={"X-CSRF-Token": csrf(page)}, data={
        "bicycle_id": server.ids["thesis"], "changes": {"c": 0.0763}, "dependent": ["IRyy", "IBxx", "IBxz", "IFyy", "zB"],
        "solve_at": 5, "speeds": "0.5:8:76"}).json()
    ref_im = _trace(page, "designer-eig", system="reference", part="imag", track=0)
    assert ref_im["x"] == pytest.approx(preview["speeds"])
    assert ref_im["y"] == pytest.approx([r[0] for r in preview["eigen"]["reference"]["imag"]], abs=1e-9)
    matched = _trace(page, "designer-eig", system="on", part="real", track=0)
    assert matched is not None
    assert page.locator("#violations li").count() >= 1  # Table 3-1 reference breaks the planar-wheel relation
    before = ref_im["y"]

    # change the trail: the plotted reference eigenvalues must move
    page.locator("#val-c").fill("0.07")
    page.wait_for_function(
        """(before) => { const t = document.getElementById('designer-eig').data.find((t) => t.meta && t.meta.system === 'reference'
             && t.meta.part === 'imag' && t.meta.track === 0); return t && t.y.some((y, i) => Math.abs(y - before[i]) > 1e-6); }""",
        arg=before)
    solved = page.evaluate("() => JSON.parse(document.getElementById('page').dataset.solved)")
    assert solved["changes"]["c"] == pytest.approx(0.07)
    check = page.request.post("/api/plots/design-preview", headers={"X-CSRF-Token": csrf(page)}, data={**solved, "speeds": "0.5:8:76"}).json()
    after = _trace(page, "designer-eig", system="reference", part="imag", track=0)
    assert after["y"] == pytest.approx([r[0] for r in check["eigen"]["reference"]["imag"]], abs=1e-9)
    # at the solve speed the matched loop equals the reference (no SIL): the residual plot is there too
    resid = _trace(page, "designer-residual", condition="M11")
    assert resid and len(resid["x"]) == 76

    # an all-speeds solve with the thesis set is impossible, and the page says why and what would work
    page.locator("#solve-mode").select_option("all_speeds")
    page.get_by_role("alert").filter(has_text="K0_12").wait_for()
    assert page.locator("#design-suggestions tbody tr").count() >= 1
    shot(page, "05-designer-infeasible")
    page.locator("#design-suggestions tbody tr").first.get_by_role("button").click()
    page.locator("#design-status .badge", has_text="solved").wait_for()
    shot(page, "06-designer-suggested")


@pytest.mark.skipif(not (THESIS_DATA / "impulse").exists(), reason=f"{THESIS_DATA} is not present")
def test_upload_recording_trial_view_and_review(page, server, tmp_path):
    login(page, server)
    page.goto("/#/trials")
    page.wait_for_selector('#page[data-ready="trials"]')
    # a broken file is refused with the line at fault
    bad = tmp_path / "eigen_normal_sil6.5n2_14.4kph.log"
    lines = (THESIS_DATA / "impulse" / "eigen_normal_sil6.5n2_14.4kph.log").read_text().splitlines()[:50]
    lines[7] = lines[7].replace(",", ",x", 1)
    bad.write_text("\n".join(lines) + "\n")
    page.set_input_files("#trial-file", str(bad))
    page.get_by_role("button", name="Upload").click()
    err = page.get_by_role("alert").filter(has_text="line 8")
    err.wait_for()

    log = THESIS_DATA / "impulse" / "eigen_normal_sil6.5n2_14.4kph.log"
    page.set_input_files("#trial-file", str(log))
    page.get_by_role("button", name="Upload").click()
    page.locator("#upload-messages .ok", has_text=log.name).wait_for()
    assert page.locator("#upload-progress").evaluate("p => p.value") == 100
    link = page.locator("#trial-list a", has_text=log.name)
    shot(page, "07-trials")
    trial_id = int(link.get_attribute("href").split("=")[1])

    link.click()
    page.wait_for_selector('#page[data-ready="trial"]')
    series = page.request.get(f"/api/plots/trials/{trial_id}/series").json()
    fitted = page.evaluate("() => document.getElementById('trial-series').data.filter((t) => t.meta && t.meta.fitted).length")
    assert fitted == len(series["fitted"]) > 0
    shapes = page.evaluate("() => document.getElementById('trial-series').layout.shapes.map((s) => [s.x0, s.x1])")
    assert [x for s in shapes for x in s] == pytest.approx([w[k] / 100 for w in series["windows"] for k in ("start", "stop")])
    shot(page, "08-trial")

    # adjust the first window by typing its rows: it is refitted as a manual window of the same length
    first = series["windows"][0]
    page.locator("#win-0-start").fill(str(first["start"] + 20))
    page.locator("#win-0-stop").fill(str(first["stop"] + 20))
    page.locator("#apply-windows").click()
    page.wait_for_function("(s) => JSON.parse(document.getElementById('page').dataset.windows)[0][0] === s", arg=first["start"] + 20)
    page.locator("#trial-windows td", has_text="manual").first.wait_for()
    refit = page.request.get(f"/api/plots/trials/{trial_id}/series?windows=" + ",".join(
        f"{w['start'] + (20 if i == 0 else 0)}:{w['stop'] + (20 if i == 0 else 0)}" for i, w in enumerate(series["windows"]))).json()
    curve = page.evaluate("() => document.getElementById('trial-series').data.find((t) => t.meta && t.meta.fitted)")
    assert curve["y"] == pytest.approx(refit["fitted"][0]["y"])
    shot(page, "09-trial-window-adjusted")

    page.locator("#open-review").click()
    page.wait_for_selector('#page[data-ready="review"]')
    fits = [e for e in series["analysis"]["weave"]]
    star = page.evaluate("""() => document.getElementById('review-eig').data.filter((t) => t.meta && t.meta.part === 'omega')
                             .map((t) => Array.from(t.y))[0]""")
    assert star == pytest.approx([e["omega"] for e in fits])
    off = page.evaluate("""() => { const t = document.getElementById('review-eig').data.find((t) => t.meta && t.meta.measured === 'off' && t.meta.part === 'imag');
                            return { ids: t.meta.trial_ids, y: Array.from(t.y) }; }""")
    assert trial_id in off["ids"]
    theory = page.request.get(f"/api/plots/designs/{server.ids['design']}/theory?speeds=1:6:51&bode_speed=4").json()
    off_w = _trace(page, "review-eig", theory="off", part="imag")
    assert off_w["y"] == pytest.approx([p[1] for p in theory["eigen"]["off"]["weave"]])
    # thesis theory: plant + SIL weave at 2 m/s is -2.770 + 7.216i
    assert off_w["y"][off_w["x"].index(2.0)] == pytest.approx(7.216, abs=2e-3)
    # and the measured weave frequency at 4 m/s is below theory (the mismatch to explain)
    assert max(e["omega"] for e in fits) < off_w["y"][off_w["x"].index(4.0)]
    lean_on = _trace(page, "review-bode-lean", theory="on", output="lean_rate_db")
    assert lean_on["y"] == pytest.approx(theory["bode"]["on"]["lean_rate_db"])
    page.locator("#review-eig").hover()
    shot(page, "10-review")
    # the values download says, per row, which bike (real or simulated) and which table it came from
    with page.expect_download() as dl:
        page.locator("#download-markers").click()
    rows = list(csv.DictReader(io.StringIO(Path(dl.value.path()).read_text())))
    mine = [r for r in rows if r["trial_id"] == str(trial_id)]
    assert mine and {r["bike"] for r in mine} == {"real"}
    assert all(r["bike"] in ("real", "simulated") for r in rows)
    served = get_json(page, "/api/plots/review")
    assert len(rows) == len(served["weave"]) + len(served["bode"])
    simulated = {str(m["trial_id"]) for k in ("weave", "bode") for m in served[k] if m.get("simulated")}
    assert {r["trial_id"] for r in rows if r["bike"] == "simulated"} == simulated


def test_gain_tables_devices_and_diagnosis_pages(page, server):
    login(page, server)
    page.goto("/#/gains")
    page.wait_for_selector('#page[data-ready="gains"]')
    page.locator("#gains-design").select_option(str(server.ids["design"]))
    page.get_by_role("button", name="Compute and store").click()
    page.wait_for_function("() => document.getElementById('gains-plot')?.data?.length === 6")
    table = page.request.get("/api/gain-tables").json()[-1]
    f1 = _trace(page, "gains-plot", gain="f1 (φ)")
    assert f1["x"] == pytest.approx(table["speeds"]) and f1["y"] == pytest.approx([r[0] for r in table["F_total"]])
    # the demo's simulated bike, chosen first, answers; loop:// below does not
    page.locator("#device-reachability .badge").filter(has_text=re.compile(r"^reachable$")).wait_for()
    # a device nobody answers on: the push is confirmed, runs with progress, and fails with its reason
    page.get_by_label("Device name").fill("bench loop")
    page.get_by_label("Serial URL").fill("loop://")
    page.get_by_role("button", name="Register device").click()
    # the demo also registers the simulated bike: wait for the new device and choose it
    page.wait_for_selector('#push-device option:has-text("bench loop")', state='attached')
    page.locator("#push-device").select_option(label="bench loop (loop://)")
    page.locator("#device-reachability .badge", has_text="not reachable").wait_for()
    page.get_by_role("button", name="Push to bike…").click()
    page.locator("dialog p", has_text="goes to bench loop").wait_for()
    page.locator("#push-confirm-name").fill("bench loop")
    shot(page, "11-gains-push-confirm")
    page.locator("#confirm-ok").click()
    page.locator("#push-status", has_text="failed").wait_for(timeout=60_000)
    assert page.locator("#push-progress").evaluate("p => p.value") == 100
    page.locator("#push-history .badge", has_text="failed").wait_for()
    shot(page, "12-gains")

    page.goto("/#/diagnosis")
    page.wait_for_selector('#page[data-ready="diagnosis"]')
    shot(page, "13-diagnosis")
