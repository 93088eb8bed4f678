"""Property-based fuzzing of every operation of the OpenAPI schema: no request may cause a 5xx.

Bounded here (a few examples per operation, SQLite); the longer run is
``tests/service/schemathesis_run.py`` (see its docstring). Skips when schemathesis is not installed.
"""

from __future__ import annotations

import os
import re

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


def _json_operations(app) -> list[tuple[str, str]]:
    """(method, path with the seeded ids filled in as 1) of every operation that takes a JSON body."""
    out = []
    for path, ops in app.openapi()["paths"].items():
        for method, op in ops.items():
            content = (op.get("requestBody") or {}).get("content", {})
            if "application/json" in content:
                out.append((method.upper(), re.sub(r"\{[^}]+\}", "1", path)))
    return out


def _deep(depth: int) -> str:
    return '{"a": ' * depth + "1" + "}" * depth


@pytest.mark.slow
def test_deep_wide_and_huge_bodies_never_5xx(fuzz_env) -> None:
    """Every JSON operation, as the admin: a body nested 100 000 deep, one 1 000 deep inside the
    first field, a wide one, and one over the size limit (413); none may answer 5xx."""
    c, h = fuzz_env.client, {**fuzz_env.h("admin"), "Content-Type": "application/json"}
    limit = fuzz_env.settings.max_json_bytes
    ops = _json_operations(c.app)
    assert len(ops) > 10
    bodies = {"deep": _deep(100_000), "deep field": '{"params": ' + _deep(1_000) + "}",
              "wide": "{" + ",".join(f'"k{i}": [{i}]' for i in range(10_000)) + "}",
              "huge": '{"name": "' + "x" * (limit + 1) + '"}'}
    for method, path in ops:
        for what, body in bodies.items():
            r = c.request(method, path, content=body, headers=h)
            assert r.status_code < 500, f"{method} {path} with a {what} body -> {r.status_code}: {r.text[:300]}"
            if what == "huge":
                assert r.status_code == 413, f"{method} {path}: {r.status_code}"
    for path in ("/api/jobs", "/api/trials", "/api/bicycles", "/api/pushes"):  # every listing still answers
        assert c.get(path, headers=fuzz_env.h("viewer")).status_code == 200, path
