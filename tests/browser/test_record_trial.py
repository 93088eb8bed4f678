"""Recording a trial from the simulated bike on the trials page: start, progress, stop, the stored trial."""

from __future__ import annotations

import pytest
from conftest import csrf, login, shot, wait_ready

from device_bridge.simbike.testing import running_simbike

pytestmark = pytest.mark.browser


def test_record_a_trial_from_the_page(page, server):
    with running_simbike() as url:
        port = url.rsplit(":", 1)[1]
        login(page, server)
        name = f"ui-simbike-{port}"
        r = page.request.post("/api/devices", headers={"X-CSRF-Token": csrf(page)},
                              data={"name": name, "serial_url": url})
        assert r.status == 201, r.text()
        page.goto("/#/trials")
        wait_ready(page, "trials")
        page.select_option("#rec-device", label=f"{name} ({url})")
        page.fill("#rec-speed", "4")
        page.fill("#rec-duration", "")  # until stopped; after the first push (3.5 s) and its decay, so the review plots get a value
        page.click("#rec-start")
        page.wait_for_function("() => /recording: [0-9.]+ s/.test(document.getElementById('rec-status').textContent)"
                               " && parseFloat(document.getElementById('rec-status').textContent.split(': ')[1]) >= 7.5", timeout=40000)
        page.click("#rec-stop")
        link = page.locator("#rec-trial-link")
        link.wait_for(timeout=30000)
        shot(page, "trials-recorded")
        assert "eigen_normal_sil6.5n2_14.4kph.log" in link.text_content()
        # never a real file's name, and marked simulated wherever it is listed (issue 16, item 2)
        tid = int(link.get_attribute("href").split("=")[1])
        stored = page.request.get(f"/api/trials/{tid}").json()
        assert stored["filename"].startswith("sim") and stored["meta"]["recording"]["simulated"] is True
        row = page.locator("#trial-list tbody tr", has=page.locator(f'a[href="#/trial?id={tid}"]'))
        assert row.locator('[data-provenance="simulated"]').count() == 1 and name in row.inner_text()
        link.click()
        wait_ready(page, "trial")
        page.locator('h1 + p [data-provenance="simulated"]').wait_for()

        # the review plots mark the simulated bike's values apart (own symbol, legend entry, hover) and can hide them
        page.goto(f"/#/review?design={server.ids['design']}")
        wait_ready(page, "review")
        sim = page.evaluate("""() => ['review-eig', 'review-bode-lean'].flatMap((d) => document.getElementById(d).data
            .filter((t) => t.meta && t.meta.measured).map((t) => ({ div: d, name: t.name, sim: t.meta.simulated, ids: t.meta.trial_ids,
              symbol: [].concat(t.marker.symbol), hover: t.hovertemplate })))""")
        mine = [t for t in sim if tid in t["ids"]]
        assert mine, f"trial {tid} has no values on the review plots: {page.request.get('/api/plots/review').json()['skipped']}"
        assert all(t["sim"] is True and t["name"].startswith("simulated bike") and "simulated" in t["hover"] for t in mine)
        assert all(not (set(s["symbol"]) & {"circle-open", "x-thin-open"}) for s in mine)
        assert not any(tid in t["ids"] for t in sim if not t["sim"])
        box = page.locator("#review-show-simulated")
        assert box.is_checked()
        box.uncheck()
        page.wait_for_function(f"""() => ['review-eig', 'review-bode-lean'].every((d) => document.getElementById(d).data
            .every((t) => !(t.meta && t.meta.trial_ids && t.meta.trial_ids.includes({tid}))))""")
        shot(page, "review-simulated-hidden")
