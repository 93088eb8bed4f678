"""docker-compose.yml and the Dockerfile run what scripts/stack-smoke.sh runs, and keep Dask private."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from refbike.sensitivity.dask_env import dask_environment

ROOT = Path(__file__).resolve().parents[2]
COMPOSE = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
SMOKE = (ROOT / "scripts" / "stack-smoke.sh").read_text()


def _in_smoke(*args: str) -> bool:
    """Whether the smoke script runs these arguments, in this order, on one line."""
    pattern = r"\s+".join(re.escape(a) if not a.startswith("$") else r"\S+" for a in args)
    return re.search(pattern, SMOKE) is not None


def test_dask_services_get_the_local_cluster_settings_and_stay_private() -> None:
    services = COMPOSE["services"]
    for name in ("dask-scheduler", "dask-worker"):
        env = {k: str(v) for k, v in services[name]["environment"].items()}
        assert env == dask_environment(), name
        assert "ports" not in services[name] and services[name]["networks"] == ["dask"], name
    assert COMPOSE["networks"]["dask"]["internal"] is True
    on_dask = sorted(n for n, s in services.items() if "dask" in s.get("networks", []))
    assert on_dask == ["dask-scheduler", "dask-worker", "worker"]
    assert all("ports" not in s for n, s in services.items() if n != "web")


def test_compose_runs_the_smoke_scripts_commands() -> None:
    services = COMPOSE["services"]
    web = services["web"]["command"][-1]
    assert web.startswith("alembic upgrade head && exec refbike serve ")
    serve = web.split("exec ", 1)[1].split()
    assert serve[:2] == ["refbike", "serve"] and _in_smoke("refbike\"", "serve", "--host", "$", "--port", "$", *serve[6:])
    assert services["web"]["environment"]["REFBIKE_JOBS_IN_PROCESS"] == "false"
    assert services["worker"]["command"] == ["python", "-m", "refbike.service.jobs"] and _in_smoke("-m", "refbike.service.jobs")
    scheduler = services["dask-scheduler"]["command"]
    assert scheduler[:2] == ["dask", "scheduler"] and _in_smoke("scheduler", "--host", "$", "--port", "$", *scheduler[4:])
    worker = services["dask-worker"]["command"]
    assert worker[:2] == ["dask", "worker"] and _in_smoke("worker", "$", "--host", "$", *worker[3:])
    assert _in_smoke("alembic\"", "upgrade", "head")
    docker = (ROOT / "Dockerfile").read_text()
    assert "pip install ." in docker and "pip install -e" not in docker


@pytest.mark.skipif(shutil.which("docker-compose") is None, reason="docker-compose is not installed (apt-get install docker-compose)")
def test_compose_file_validates() -> None:
    run = subprocess.run(["docker-compose", "-f", str(ROOT / "docker-compose.yml"), "config", "-q"], capture_output=True,
                         text=True, env={**os.environ, "POSTGRES_PASSWORD": "x"}, timeout=120)
    assert run.returncode == 0, run.stderr
