"""A lab member's first day in the browser (issue 16): each test walks one page as a new user would and
checks the numbers behind what is drawn against the API. Waits are on conditions, never sleeps."""

from __future__ import annotations

import csv
import io
import re

import pytest
from conftest import THESIS_DATA, csrf, get_json, login, wait_ready
from layout import shots_at_widths

pytestmark = pytest.mark.browser

SNAKE = re.compile(r"\b[a-z]+_[a-z_]+\b")


def _download(pg, selector) -> tuple[str, str]:
    """Click a download button; the file's suggested name and its text (one click, one file)."""
    with pg.expect_download() as info:
        pg.locator(selector).click()
    d = info.value
    return d.suggested_filename, open(d.path(), encoding="utf-8").read()


def _rows(text):
    return list(csv.reader(io.StringIO(text)))


def _plotted(pg, div):
    return pg.evaluate("""(div) => document.getElementById(div).data.map((t) => ({ name: t.name, meta: t.meta || {},
        visible: t.visible === undefined ? true : t.visible, yaxis: t.yaxis || 'y', x: Array.from(t.x || []), y: Array.from(t.y || []) }))""", div)


def _axis_ranges(pg, div):
    return pg.evaluate("""(div) => { const fl = document.getElementById(div)._fullLayout;
        return { y: fl.yaxis.range.slice(), y2: fl.yaxis2 ? fl.yaxis2.range.slice() : null }; }""", div)


def _all_roots_on_axes(pg, div):
    ranges = _axis_ranges(pg, div)
    for t in _plotted(pg, div):
        if t["visible"] is not True:
            continue
        lo, hi = sorted(ranges["y2" if t["yaxis"] == "y2" else "y"])
        ys = [y for y in t["y"] if y is not None]
        assert all(lo <= y <= hi for y in ys), (div, t["name"], min(ys), max(ys), lo, hi)


def test_designer_groups_parameters_names_modes_and_clears_stale_results(page, server):
    """Items 5, 6, 8 (designer), 11 (residual download)."""
    login(page, server)
    page.goto(f"/#/designer?bicycle={server.ids['thesis']}")
    ready = lambda pg: pg.wait_for_function("() => document.getElementById('designer-eig')?.data?.length > 0")  # noqa: E731
    ready(page)
    # 5: grouped by body in the paper's order, one row per parameter with one role control
    bodies = page.evaluate("""() => [...document.querySelectorAll('#param-picks tbody')].map((b) => [b.dataset.body,
        [...b.querySelectorAll('select.role')].map((s) => s.id.slice(5))])""")
    assert [b for b, _ in bodies] == ["R", "B", "H", "F", "geometry"]
    assert dict(bodies)["R"] == ["rR", "mR", "IRxx", "IRyy"] and dict(bodies)["geometry"] == ["w", "c", "lam"]
    assert sum(len(n) for _, n in bodies) == 25
    # the solve controls come before the 25 parameters: a few Tab presses from the plant
    page.locator("#design-bicycle").focus()
    presses = 0
    while page.evaluate("() => document.activeElement.id") != "solve-mode":
        page.keyboard.press("Tab")
        presses += 1
        assert presses <= 6, f"solve_at not reached after {presses} Tab presses"
    for width, found in shots_at_widths(page, "designer", ready).items():
        assert not found, (width, found)

    # 8: modes named and coloured, every root on the axes
    traces = _plotted(page, "designer-eig")
    assert {t["meta"].get("mode") for t in traces} >= {"weave", "capsize", "castor"}
    assert any(t["name"].startswith("weave") for t in traces) and any(t["name"].startswith("castor") for t in traces)
    _all_roots_on_axes(page, "designer-eig")
    body = {"bicycle_id": server.ids["thesis"], "changes": {"c": 0.0763}, "dependent": ["IRyy", "IBxx", "IBxz", "IFyy", "zB"],
            "solve_at": 5, "speeds": "0.5:8:76", "sil": None}
    preview = page.request.post("/api/plots/design-preview", headers={"X-CSRF-Token": csrf(page)}, data=body).json()
    labels = preview["eigen"]["reference"]["labels"]
    for t in traces:
        if t["meta"].get("system") == "reference":
            assert t["meta"]["mode"] == labels[t["meta"]["track"]]

    # 11: the residual plot's numbers, one click one file
    name, text = _download(page, "#download-residual")
    rows = _rows(text)
    r = preview["residual_per_speed"]
    assert name.endswith(".csv") and rows[0] == ["speed_mps", *r["conditions"]] and len(rows) == 1 + len(r["speeds"])
    assert [float(x) for x in rows[1][1:]] == pytest.approx(r["values"][0])

    # 6: a failed solve leaves no old plots, reference or downloads behind
    page.locator("#solve-mode").select_option("all_speeds")
    page.get_by_role("alert").filter(has_text="K0_12").wait_for()
    assert page.evaluate("() => (document.getElementById('designer-eig').data || []).length") == 0
    assert page.locator("#download-residual").count() == 0 and page.locator("#design-reference button").count() == 0
    assert page.get_attribute("#page", "data-solved") is None
    # each speed: violations grouped by constraint with the speed range and the worst margin; no "null"
    page.locator("#solve-mode").select_option("each_speed")
    page.locator("#design-status .badge", has_text="solved").wait_for()
    each = page.request.post("/api/plots/design-preview", headers={"X-CSRF-Token": csrf(page)},
                             data={**body, "solve_at": "each_speed"}).json()
    constraints = {v["constraint"] for v in each["feasibility"]["violations"]}
    items = page.locator("#violations li")
    assert 0 < items.count() == len(constraints) < len(each["feasibility"]["violations"])
    assert all("m/s" in t and "worst margin" in t for t in items.all_inner_texts())
    assert "null" not in page.locator("#page").inner_text()


def test_bicycle_eigenvalues_by_mode_with_critical_speeds_and_download(page, server):
    """Items 8 (bicycle page), 11 (eigenvalues with mode names as columns) and 3 (checks in the editor)."""
    login(page, server)
    bike = server.ids["benchmark"]
    page.goto(f"/#/bicycle?id={bike}")
    ready = lambda pg: wait_ready(pg, "bicycle")  # noqa: E731
    ready(page)
    for width, found in shots_at_widths(page, "bicycle", ready).items():
        assert not found, (width, found)
    e = get_json(page, f"/api/bicycles/{bike}/eigenvalues?speeds=0:10:101")
    marks = page.evaluate("() => JSON.parse(document.getElementById('page').dataset.critical)")
    assert {m["mode"]: m["speed"] for m in marks} == pytest.approx({"weave": e["weave_speed"], "capsize": e["capsize_speed"]})
    assert e["weave_speed"] == pytest.approx(4.29, abs=0.01)  # the benchmark's weave speed (Meijaard et al. 2007)
    shapes = page.evaluate("() => document.getElementById('bicycle-eig').layout.shapes.map((s) => s.x0)")
    assert shapes == pytest.approx([e["weave_speed"], e["capsize_speed"]])
    legend = {t["name"] for t in _plotted(page, "bicycle-eig")}
    assert {"weave", "capsize", "castor"} <= legend
    _all_roots_on_axes(page, "bicycle-eig")
    name, text = _download(page, "#download-eigen")
    rows = _rows(text)
    assert rows[0][:5] == ["speed_mps", "weave_real", "weave_imag", "capsize_real", "castor_real"]
    i = e["speeds"].index(5.0)
    assert [float(x) for x in rows[1 + i][1:3]] == pytest.approx(e["modes"]["weave"][i])
    assert float(rows[1 + i][4]) == pytest.approx(e["modes"]["castor"][i][0])

    # item 3: the editor checks while typing; an impossible value is marked at its field and not saved
    head = get_json(page, f"/api/bicycles/{bike}")["head_version"]
    page.locator("#param-mB").fill("-3")
    page.locator("#check-mB .bad", has_text="impossible").wait_for()
    assert "invalid" in page.locator("#param-mB").get_attribute("class")
    page.locator("#param-IRyy").fill("0.5")  # more than 2 IRxx: possible, suspicious
    page.locator("#check-IRyy .warn", has_text="triangle").wait_for()
    page.locator("#check-IRxx .warn", has_text="triangle").wait_for()
    page.get_by_role("button", name="Save as new revision").click()
    page.get_by_role("alert").filter(has_text="physically impossible").wait_for()
    assert get_json(page, f"/api/bicycles/{bike}")["head_version"] == head
    page.locator("#param-mB").fill("85")
    page.wait_for_function("() => !document.querySelector('#check-mB .bad')")
    assert page.locator("#check-IRyy .warn").count() >= 1


@pytest.mark.skipif(not (THESIS_DATA / "impulse").exists(), reason=f"{THESIS_DATA} is not present")
def test_trial_windows_readable_zoomable_and_nudged_from_the_keyboard(page, server):
    """Item 12."""
    log = THESIS_DATA / "impulse" / "eigen_mm_sil6.5n2_12.6kph.log"
    login(page, server)
    r = page.request.post("/api/trials", headers={"X-CSRF-Token": csrf(page)},
                          multipart={"file": {"name": log.name, "mimeType": "text/plain", "buffer": log.read_bytes()}})
    assert r.status == 201, r.text()
    tid = r.json()["id"]
    page.goto(f"/#/trial?id={tid}")
    ready = lambda pg: wait_ready(pg, "trial")  # noqa: E731
    ready(page)
    for width, found in shots_at_widths(page, "trial", ready).items():
        assert not found, (width, found)
    series = get_json(page, f"/api/plots/trials/{tid}/series")
    n = len(series["windows"])
    assert n >= 3
    # every row and the buttons under the table are on the page, none in a small scrolling box
    assert page.evaluate("""() => { const t = document.querySelector('#trial-windows table');
        for (let a = t.parentElement; a; a = a.parentElement) { const o = getComputedStyle(a).overflowY; if (o === 'auto' || o === 'scroll') return false; }
        return true; }""")
    assert page.locator("#trial-windows tbody tr").count() == n
    assert "null" not in page.locator("#page").inner_text()
    page.locator("#apply-windows").scroll_into_view_if_needed()
    assert page.locator("#apply-windows").is_visible()

    # zoom to the second window: it is grabbable (wide on screen), and the whole trial comes back
    page.locator("#win-1-zoom").click()
    page.wait_for_function("() => document.getElementById('page').dataset.zoom === '1'")
    width_px = page.evaluate("""() => { const gd = document.getElementById('trial-series'), xa = gd._fullLayout.xaxis, s = gd.layout.shapes[1];
        return xa.l2p(s.x1) - xa.l2p(s.x0); }""")
    assert width_px > 150
    # keyboard: on the focused row, two presses of the right arrow move the window 20 rows
    w = series["windows"][1]
    page.locator("#win-row-1").focus()
    page.keyboard.press("ArrowRight")
    page.keyboard.press("ArrowRight")
    assert page.locator("#win-1-start").input_value() == str(w["start"] + 20)
    assert page.locator("#win-1-stop").input_value() == str(w["stop"] + 20)
    page.locator("#windows-pending").wait_for()
    page.locator("#apply-windows").click()
    page.wait_for_function("() => document.getElementById('page').dataset.windowsFrom === 'stored'")
    kept = get_json(page, f"/api/trials/{tid}/windows")["current"]["windows"]
    assert kept[1] == [w["start"] + 20, w["stop"] + 20]
    assert kept[0] == [series["windows"][0]["start"], series["windows"][0]["stop"]]
    page.locator("#zoom-all").click()
    page.wait_for_function("() => document.getElementById('page').dataset.zoom === ''")


def settle_gains(page) -> None:
    """Wait until the gains page has drawn its push history and its reachability probe has answered.

    Both land after the device form is on the page and move it down; a click aimed while they
    land can miss the button (seen in CI under load).
    """
    wait_ready(page, "gains")
    page.wait_for_function("() => !(document.getElementById('device-reachability')?.textContent || '').includes('checking')")


def test_push_shows_the_safety_gate_and_one_table_hash(page, server):
    """Items 4 and 10 (a device URL without a scheme)."""
    from device_bridge.simbike.testing import running_simbike

    login(page, server)
    page.goto("/#/gains")
    wait_ready(page, "gains")
    page.locator("#gains-design").select_option(str(server.ids["design"]))
    page.get_by_role("button", name="Compute and store").click()
    page.wait_for_function("() => document.getElementById('gains-plot')?.data?.length === 6")
    table = page.request.get("/api/gain-tables").json()[-1]
    page.wait_for_url(f"**/#/gains?table={table['id']}")
    settle_gains(page)
    assert page.locator("#table-hash").inner_text() == table["content_hash"][:12]
    # a URL without a scheme is refused at the field, in words
    page.get_by_label("Device name").fill("no scheme")
    page.get_by_label("Serial URL").fill("127.0.0.1:5760")
    page.get_by_role("button", name="Register device").click()
    page.locator("#device-message [role=alert]", has_text="not a serial URL").wait_for()
    assert not [d for d in page.request.get("/api/devices").json() if d["name"] == "no scheme"]
    with running_simbike() as url:
        name = f"gate-bike-{url.rsplit(':', 1)[1]}"
        page.get_by_label("Device name").fill(name)
        page.get_by_label("Serial URL").fill(url)
        page.get_by_role("button", name="Register device").click()
        page.wait_for_selector(f'#push-device option:has-text("{name}")', state="attached")
        settle_gains(page)
        page.locator("#push-device").select_option(label=f"{name} ({url})")
        page.get_by_role("button", name="Push to bike…").click()
        page.locator("#push-confirm-name").fill(name)
        page.locator("#confirm-ok").click()
        page.locator("#push-status .ok", has_text="succeeded").wait_for(timeout=60_000)
        # the simulated bike goes away with this test: retire it so no later page probes a dead port
        dev = next(d for d in page.request.get("/api/devices").json() if d["name"] == name)
        r = page.request.patch(f"/api/devices/{dev['id']}", headers={"X-CSRF-Token": csrf(page)}, data={"version": dev["version"], "retired": True})
        assert r.ok, r.text()
    push = page.request.get("/api/pushes").json()[0]
    # the gate's report on a push that passed: each check with its value and limit
    rows = page.locator("#push-safety tbody tr")
    assert rows.count() == len(push["safety"]["checks"]) >= 3
    for i, check in enumerate(push["safety"]["checks"]):
        cells = rows.nth(i).locator("td").all_inner_texts()
        assert cells[1] == "passed"
        if check.get("limit") is not None:
            assert float(cells[3]) == pytest.approx(check["limit"], rel=1e-3)
    # one hash: the table's, on the page, in the push record and its detail
    assert push["table_hash"] == table["content_hash"]
    assert table["content_hash"][:12] in push["detail"]
    history = page.locator("#push-history tbody tr").first
    assert table["content_hash"][:12] in history.inner_text()
    history.locator("summary", has_text="passed").click()
    assert history.locator("tbody tr").count() == len(push["safety"]["checks"])
    for width, found in shots_at_widths(page, "gains", lambda pg: wait_ready(pg, "gains")).items():
        assert not found, (width, found)


MIS_TAGGED = "run3_tuesday.log"  # a thesis recording renamed: nothing can be read from its name
FIRST_DAY = ["eigen_normal_sil6.5n2_5.4kph.log", "eigen_normal_sil6.5n2_18kph.log", "eigen_mm_sil6.5n2_5.4kph.log",
             "eigen_mm_sil6.5n2_18kph.log"]


@pytest.mark.slow
@pytest.mark.skipif(not (THESIS_DATA / "impulse").exists(), reason=f"{THESIS_DATA} is not present")
def test_first_user_from_upload_to_a_printable_diagnosis(page, server):
    """Items 1, 2 (provenance shown), 7, 9, 10, 11: upload with one mis-tagged file, see why the picker
    leaves it out, correct it on its page, run the default diagnosis and read and print its report, with
    no error, raw JSON or dead end on the way."""
    login(page, server)
    page.goto("/#/trials")
    wait_ready(page, "trials")
    files = [THESIS_DATA / "impulse" / f for f in FIRST_DAY]
    payloads = [{"name": f.name, "mimeType": "text/plain", "buffer": f.read_bytes()} for f in files]
    payloads.append({"name": MIS_TAGGED, "mimeType": "text/plain", "buffer": (THESIS_DATA / "impulse" / "eigen_mm_sil6.5n2_7.2kph.log").read_bytes()})
    page.set_input_files("#trial-file", payloads)
    page.get_by_role("button", name="Upload").click()
    for f in FIRST_DAY:
        page.locator("#upload-messages .ok", has_text=f).wait_for()
    note = page.locator("#upload-messages .ok", has_text=MIS_TAGGED)
    note.wait_for()
    assert "set them on the trial page" in note.inner_text()
    assert page.locator("#upload-percent").inner_text() == "100 %"
    trials = {t["filename"]: t for t in page.request.get("/api/trials").json()}
    assert "null" not in page.locator("#page").inner_text()
    # 2: every listed trial says where it came from
    assert page.locator("#trial-list tbody tr [data-provenance]").count() == len(trials)

    page.goto("/#/diagnosis")
    wait_ready(page, "diagnosis")
    bad = trials[MIS_TAGGED]["id"]
    box = page.locator(f"#diag-trial-{bad}")
    assert not box.is_checked() and box.is_disabled()
    assert "kind" in page.locator(f"#diag-why-{bad}").inner_text()
    assert page.locator(f"#diag-why-{bad} a").get_attribute("href") == f"#/trial?id={bad}"
    for f in FIRST_DAY:
        assert page.locator(f"#diag-trial-{trials[f]['id']}").is_checked()
    # 1: the way out: say on the trial page what the trial is (the old values stay in its history)
    page.locator(f"#diag-why-{bad} a").click()
    wait_ready(page, "trial")
    page.locator("#meta-unknown").wait_for()
    assert "null" not in page.locator("#page").inner_text()
    page.locator("#meta-kind").select_option("impulse")
    page.locator("#meta-controller").select_option("mm")
    page.locator("#meta-speed").fill("2")
    page.locator("#meta-notes").fill("renamed on the laptop: eigen_mm 7.2 kph")
    page.locator("#meta-save").click()
    page.wait_for_function("() => document.getElementById('page')?.dataset.ready === 'trial' && !document.getElementById('meta-unknown')")
    fixed = get_json(page, f"/api/trials/{bad}")
    assert (fixed["kind"], fixed["controller"], fixed["speed_mps"]) == ("impulse", "mm", 2.0)
    (event,) = get_json(page, f"/api/trials/{bad}/history")
    assert event["detail"]["old"]["kind"] is None and event["detail"]["new"]["kind"] == "impulse"
    page.locator("#meta-history summary").click()
    assert "unknown" not in page.locator("#meta-history").inner_text() and "impulse" in page.locator("#meta-history").inner_text()
    page.locator("#trial-series .main-svg").first.wait_for()  # analysed now
    page.goto("/#/diagnosis")
    wait_ready(page, "diagnosis")
    assert page.locator(f"#diag-trial-{bad}").is_checked() and page.locator(f"#diag-why-{bad}").count() == 0
    page.locator("#diag-design").select_option(str(server.ids["design"]))
    # 7: every status the page shows while the job runs, kept for the checks below
    page.evaluate("""() => { window.__statuses = []; const el = document.getElementById('diag-status');
        new MutationObserver(() => window.__statuses.push(el.textContent)).observe(el, { childList: true, characterData: true, subtree: true }); }""")
    page.get_by_role("button", name="Diagnose").click()
    page.wait_for_function("() => /[?&]run=\\d+/.test(location.hash)", timeout=300_000)
    page.wait_for_function("() => document.getElementById('diag-cmp-sigma')?.data?.length > 0", timeout=60_000)
    statuses = page.evaluate("() => window.__statuses")
    # the stage in words with the time so far and an estimate of the time left, never an identifier
    assert any(" so far" in t and "left)" in t for t in statuses), statuses[-5:]
    assert not [t for t in statuses if SNAKE.search(t)], [t for t in statuses if SNAKE.search(t)][:3]
    run_id = int(page.evaluate("() => new URLSearchParams(location.hash.split('?')[1]).get('run')"))
    run = page.request.get(f"/api/diagnosis-runs/{run_id}").json()
    assert {bad, *(trials[f]["id"] for f in FIRST_DAY)} <= set(run["trial_ids"])
    report = run["job"]["result"]
    text = page.locator("#diag-report").inner_text()
    # 10: words, not identifiers; no raw JSON
    assert not SNAKE.search(text), SNAKE.findall(text)[:5]
    assert "{" not in text and "(field:" not in text
    assert not re.search(r"\b(\d+(?:\.\d+)?)–\1 Hz", text)
    assert page.locator("#diag-ranking li").count() == len(report["ranking"])

    # 9: the sampled nominal is shown and explained; the continuous model on request
    page.locator("#diag-theory-note summary").click()
    assert "continuous model" in page.locator("#diag-theory-note").inner_text().lower()
    sigma = _plotted(page, "diag-cmp-sigma")
    assert [t["visible"] for t in sigma if t["meta"].get("series") == "continuous"] == ["legendonly"] * 2
    page.locator("#diag-theory").select_option("both")
    page.wait_for_function("() => document.getElementById('diag-cmp-sigma').data.filter((t) => t.meta.series === 'continuous').every((t) => t.visible === true)")
    cont = next(t for t in _plotted(page, "diag-cmp-sigma") if t["meta"] == {"series": "continuous", "controller": "mm"})
    theory = page.request.get(f"/api/plots/designs/{server.ids['design']}/theory?speeds={cont['x'][0]:.2f}:{cont['x'][-1]:.2f}:{len(cont['x'])}").json()
    assert cont["y"] == pytest.approx([p[0] for p in theory["eigen"]["on"]["weave"]])

    # 11: downloads of the plotted numbers and the report, and a printable page
    name, text = _download(page, "#diag-download-comparison")
    rows = _rows(text)
    weave = report["comparison"]["weave"]
    assert len([r for r in rows[1:] if r[0] == "weave"]) == 2 * len(weave)
    first = next(r for r in rows[1:] if r[4] == "sigma_1_per_s" and r[1] == weave[0]["controller"] and float(r[2]) == weave[0]["speed_mps"])
    assert float(first[5]) == pytest.approx(weave[0]["sigma"]) and float(first[7]) == pytest.approx(weave[0]["nominal"]["sigma"])
    name, text = _download(page, "#diag-download-ranking")
    assert [r[3] for r in _rows(text)[1:]] == [str(e["delta_bic"]) for e in report["ranking"]]
    name, text = _download(page, "#diag-download-json")
    assert name.endswith(".json") and '"ranking"' in text
    page.emulate_media(media="print")
    assert not page.locator("header.top").is_visible() and not page.locator("#diag-run").is_visible()
    assert page.locator("#diag-ranking").is_visible()
    page.emulate_media(media="screen")
    for width, found in shots_at_widths(page, "diagnosis-report", lambda pg: pg.wait_for_function(
            "() => document.getElementById('diag-ranking-plot')?.data?.length > 0")).items():
        assert not found, (width, found)

    # 9 on the review page: either theory, explained
    page.goto(f"/#/review?design={server.ids['design']}")
    wait_ready(page, "review")
    assert page.locator("#review-note").count() == 1
    page.locator("#review-theory").select_option("both")
    page.wait_for_function("() => document.getElementById('page').dataset.theory === 'both'")
    sampled = [t for t in _plotted(page, "review-eig") if t["meta"].get("sampled") == "on" and t["meta"]["part"] == "real"]
    assert sampled and sampled[0]["y"] == pytest.approx([w["nominal"]["sigma"] for w in weave if w["controller"] == "mm"])
    marks = page.evaluate("() => JSON.parse(document.getElementById('page').dataset.critical)")
    assert all(m["mode"] in ("weave", "capsize") for m in marks)
    for width, found in shots_at_widths(page, "review", lambda pg: wait_ready(pg, "review")).items():
        assert not found, (width, found)


def test_every_other_page_at_both_widths(page, server):
    """Screenshots of the pages not walked above, at 1400 and 1000 px, with no text over text."""
    page.goto("/#/login")
    for width, found in shots_at_widths(page, "login", lambda pg: pg.wait_for_selector("#login-username")).items():
        assert not found, ("login", width, found)
    login(page, server)
    for name, hash_, ready in [
        ("bicycles", "#/bicycles", lambda pg: wait_ready(pg, "bicycles")),
        ("trials", "#/trials", lambda pg: wait_ready(pg, "trials")),
        ("diagnosis", "#/diagnosis", lambda pg: wait_ready(pg, "diagnosis")),
        ("sensitivity", "#/sensitivity", lambda pg: wait_ready(pg, "sensitivity")),
    ]:
        page.goto(hash_)
        ready(page)
        for width, found in shots_at_widths(page, name, ready).items():
            assert not found, (name, width, found)
