"""The design preview and the saved design run one feasibility check and agree on it."""

from __future__ import annotations

import re

import pytest

from refbike.service.demo_data import THESIS_PLANT
from svc_support import Env

DEPENDENT = ["IRyy", "IBxx", "IBxz", "IFyy", "zB"]


def _where(messages: list[str]) -> list[str]:
    """The speed each violation names (``at 2.5 m/s: ...``), or ``""`` for a constant reference."""
    return [m.group(1) if (m := re.match(r"at (\S+) m/s: ", text)) else "" for text in messages]


@pytest.mark.parametrize("solve_at", ["each_speed", 5.0])
def test_preview_and_saved_design_report_the_same_violations(env: Env, solve_at) -> None:
    c, h = env.client, env.h("designer")
    bid = c.post("/api/bicycles", json={"document": THESIS_PLANT}, headers=h).json()["id"]
    body = {"bicycle_id": bid, "changes": {"c": 0.0763}, "dependent": DEPENDENT, "solve_at": solve_at}
    preview = c.post("/api/plots/design-preview", json={**body, "speeds": "1:6:6", "suggest": False}, headers=h).json()
    saved = c.post("/api/designs", json={"name": "thesis", **body}, headers=h).json()["current"]
    assert preview["status"] == saved["status"] == "solved"
    shown, kept = preview["feasibility"], saved["violations"]
    assert shown["feasible"] is saved["feasible"] is False  # the thesis reference breaks IFyy's bounds
    assert kept and len(shown["violations"]) == len(kept)
    assert _where([v["message"] for v in shown["violations"]]) == _where(kept)
    assert all(v["constraint"] in line for v, line in zip(shown["violations"], kept, strict=True))
