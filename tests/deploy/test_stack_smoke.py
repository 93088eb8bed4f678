"""scripts/stack-smoke.sh: the compose stack's commands natively, driven through the HTTP API.

Marked ``stack`` and left out of the default run (minutes of work): ``pytest -m stack tests/deploy``.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
pytestmark = pytest.mark.stack


def test_the_stack_runs_every_job_to_success() -> None:
    run = subprocess.run(["bash", str(ROOT / "scripts" / "stack-smoke.sh"), sys.executable], capture_output=True,
                         text=True, timeout=1500)
    print(run.stdout[-4000:])
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]
    assert "stack-smoke: all " in run.stdout and "jobs succeeded" in run.stdout
    assert "needed SIGKILL" not in run.stdout
