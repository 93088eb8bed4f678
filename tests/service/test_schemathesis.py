"""Property-based fuzzing of every operation of the OpenAPI schema: no request may cause a 5xx.

Bounded here (a few examples per operation, SQLite); the longer run is
``tests/service/schemathesis_run.py`` (see its docstring). Skips when schemathesis is not installed.
"""

from __future__ import annotations

import os

import pytest

schemathesis = pytest.importorskip("schemathesis")
from hypothesis import HealthCheck, settings  # noqa: E402  (installed with schemathesis)

from refbike.service.migrate import upgrade  # noqa: E402
from svc_support import make_env, seed_world  # noqa: E402

MAX_EXAMPLES = int(os.environ.get("REFBIKE_FUZZ_EXAMPLES", "4"))


@pytest.fixture(scope="module")
def fuzz_env(tmp_path_factory):
    url = f"sqlite:///{tmp_path_factory.mktemp('fuzz') / 'fuzz.db'}"
    upgrade(url)
    gen = make_env(url)
    env = next(gen)
    seed_world(env)  # so that generated ids often hit stored rows
    yield env
    gen.close()


@pytest.fixture(scope="module")
def api_schema(fuzz_env):
    return schemathesis.openapi.from_asgi("/openapi.json", fuzz_env.client.app, headers=fuzz_env.h("viewer"))


schema = schemathesis.pytest.from_fixture("api_schema")


@schema.parametrize()
@settings(max_examples=MAX_EXAMPLES, deadline=None, derandomize=True,
          suppress_health_check=list(HealthCheck))
def test_no_server_errors(case, fuzz_env) -> None:
    response = case.call(headers=fuzz_env.h("admin"))
    assert response.status_code < 500, f"{case.method} {case.formatted_path} -> {response.status_code}: {response.text[:500]}"
