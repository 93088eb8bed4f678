"""Closing the loop in the browser: Compensate on a succeeded diagnosis run draws the predicted weave
before and after against reference + SIL from the stored table, states what is uncompensable and
links to the gains page, which shows the block and the run; "Check against trials" shows nominal
against diagnosed fit; the review page sets trials with a compensated table beside the reference.

The run's report is written into the server's database as if the diagnosis had run (a diagnosis
takes minutes; what follows it is what is tested here). Plotted numbers are read from the plotly divs.
"""

from __future__ import annotations

import pytest
from conftest import THESIS_DATA, csrf, login, shot, wait_ready

pytestmark = pytest.mark.browser

LOG = THESIS_DATA / "impulse" / "eigen_mm_sil6.5n2_9kph.log"  # no other browser test uploads it
REPORT = {
    "verdict": "explained", "mismatch": [], "fit": {"nominal": {"weave_mm": 0.5}, "best": {"weave_mm": 0.1}},
    "ranking": [{"label": "motor_torque_gain", "explanation": "the motor delivers 0.85 of the command", "delta_bic": -40.0,
                 "error_before": 0.5, "error_after": 0.1, "errors": {},
                 "effects": [{"effect": "motor_torque_gain", "parameters": {"k": 0.85}, "ci95": {"k": [0.8, 0.9]}, "scope": "all"}]}],
}


def _succeeded_run(server, trial_id: int) -> int:
    from sqlalchemy.orm import Session

    from refbike.service.db import make_engine
    from refbike.store import repositories as repo
    from refbike.store.models import DiagnosisRun, Job

    engine = make_engine(f"sqlite:///{server.log.parent / 'data' / 'refbike.db'}")
    try:
        with Session(engine) as db:
            rev = repo.design_revision(db, server.ids["design"], None)
            job = Job(kind="diagnosis", params={"trial_ids": [trial_id], "design_revision_id": rev.id}, status="succeeded",
                      progress=1.0, result=REPORT)
            db.add(job)
            db.flush()
            run = DiagnosisRun(design_revision_id=rev.id, trial_ids=[trial_id], job_id=job.id)
            db.add(run)
            db.commit()
            return run.id
    finally:
        engine.dispose()


def _traces(pg, div):
    return pg.evaluate("""(div) => document.getElementById(div).data.map((t) => ({ meta: t.meta || {},
        x: Array.from(t.x), y: Array.from(t.y) }))""", div)


@pytest.mark.skipif(not LOG.exists(), reason=f"{LOG} is not present")
def test_compensate_check_push_page_and_review(page, server):
    login(page, server)
    r = page.request.post("/api/trials", headers={"X-CSRF-Token": csrf(page)},
                          multipart={"file": {"name": LOG.name, "mimeType": "text/plain", "buffer": LOG.read_bytes()}})
    assert r.status == 201, r.text()
    tid = r.json()["id"]
    run = _succeeded_run(server, tid)

    page.goto(f"/#/diagnosis?run={run}")
    wait_ready(page, "diagnosis")
    assert "motor torque" in page.locator("#diag-model").inner_text()
    page.locator("#diag-compensate").click()
    page.wait_for_function("() => document.getElementById('diag-comp-sigma')?.data?.length === 3", timeout=90_000)
    (table,) = page.request.get(f"/api/diagnosis-runs/{run}/gain-tables").json()
    pred = table["compensation"]["predicted"]
    for div, idx in (("diag-comp-sigma", 0), ("diag-comp-omega", 1)):
        for t in _traces(page, div):
            assert t["x"] == pytest.approx(pred["speeds"])
            assert t["y"] == pytest.approx([z[idx] for z in pred[t["meta"]["series"]]]), (div, t["meta"])
    assert "motor torque command divided by 0.85" in page.locator("#diag-comp-table").inner_text()
    assert "Nothing" in page.locator("#diag-uncompensable").inner_text()  # a motor factor is inverted exactly
    shot(page, "20-diagnosis-compensated")

    # the model checked against a trial: the page's numbers are the job's
    page.locator(f"#diag-val-trial-{tid}").check()
    page.locator("#diag-validate").click()
    page.locator("#diag-val-fit").wait_for(timeout=120_000)
    (job,) = [j for j in page.request.get(f"/api/diagnosis-runs/{run}/validations").json() if j["status"] == "succeeded"]
    fit = job["result"]["fit"]
    assert page.locator("#diag-val-fit tbody tr").count() == len(fit["nominal"]) > 0
    first = page.locator("#diag-val-fit tbody tr").first.locator("td")
    key = next(iter(fit["nominal"]))
    assert float(first.nth(1).inner_text()) == pytest.approx(fit["nominal"][key], rel=1e-3)
    assert float(first.nth(2).inner_text()) == pytest.approx(fit["best"][key], rel=1e-3)

    # to the gains page: the block and the run it came from
    page.locator("#diag-comp-link").click()
    wait_ready(page, "gains")
    block = page.locator("#gains-compensation")
    assert "motor torque gain" in block.inner_text() and "0.85" in block.inner_text()
    assert page.locator("#gains-run-link").get_attribute("href") == f"#/diagnosis?run={run}"

    # the review page: tag the trial with the compensated table, it is drawn as a compensated trial
    page.goto(f"/#/review?design={server.ids['design']}")
    wait_ready(page, "review")
    page.wait_for_function("() => document.getElementById('review-compensation')?.data?.length > 0", timeout=60_000)
    page.locator("#review-tags-details summary").click()
    page.locator(f"#review-tag-{tid}").select_option(str(table["id"]))
    page.locator(f"#review-tag-save-{tid}").click()
    page.wait_for_function("""(tid) => (document.getElementById('review-compensation')?.data || [])
        .some((t) => t.meta?.series === 'compensated' && t.meta.trial_ids.includes(tid))""", arg=tid, timeout=60_000)
    assert page.request.get(f"/api/trials/{tid}/gain-table").json()["compensated"] is True
    comp = [t for t in _traces(page, "review-compensation") if t["meta"].get("series") == "compensated"]
    markers = page.request.get("/api/plots/review", params={"trial_ids": str(tid)}).json()["weave"]
    assert comp and sorted(comp[0]["y"]) == pytest.approx(sorted(m["sigma"] for m in markers if m["accepted"]))
    shot(page, "21-review-compensated")
