"""scripts/stack-smoke.sh: the compose stack's commands natively, driven through the HTTP API.

Marked ``stack`` and run only when that marker is asked for (minutes of work; ``make stack``,
i.e. ``pytest -m stack tests/deploy``): ``make test``'s ``-m slow`` / ``-m "not slow"`` skip it.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.stack


def test_the_stack_runs_every_job_to_success(request) -> None:
    if not re.search(r"(?<!not )\bstack\b", request.config.getoption("markexpr") or ""):
        pytest.skip("the stack smoke runs only with -m stack (make stack)")
    run = subprocess.run(["bash", str(ROOT / "scripts" / "stack-smoke.sh"), sys.executable], capture_output=True,
                         text=True, timeout=1500)
    print(run.stdout[-4000:])
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]
    assert "stack-smoke: all " in run.stdout and "jobs succeeded" in run.stdout
    assert "needed SIGKILL" not in run.stdout
