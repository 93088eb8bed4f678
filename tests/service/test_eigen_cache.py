"""The eigenvalue cache: a hit answers the bytes a miss computed, it is keyed on the immutable
revision (a new revision is never served the old one's results) and on the speed grid, it is
bounded, and it keeps no failures."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from refbike.service.eigen_cache import EigenCache, grid_key
from svc_support import BENCHMARK_DOC, Env


def _doc(**changes):
    doc = copy.deepcopy(BENCHMARK_DOC)
    doc["parameters"].update(changes)
    return doc


def _cache(env: Env) -> EigenCache:
    return env.client.app.state.eigen_cache


def test_lru_is_bounded_by_bytes_and_keeps_the_recently_used() -> None:
    cache = EigenCache(max_bytes=10)
    cache.put("a", b"1234")
    cache.put("b", b"1234")
    assert cache.get("a") == b"1234"  # a is now the most recent
    cache.put("c", b"1234")  # 12 bytes > 10: the least recently used (b) goes
    assert cache.get("b") is None and cache.get("a") == b"1234" and cache.get("c") == b"1234"
    assert cache.size == 8 and len(cache) == 2
    cache.put("a", b"12")  # replacing an entry accounts for its old size
    assert cache.size == 6
    cache.put("huge", b"x" * 11)  # larger than the whole cache: not kept, nothing evicted
    assert cache.get("huge") is None and len(cache) == 2
    assert EigenCache(max_bytes=0).get_or_compute("k", lambda: b"v") == b"v"  # 0 keeps nothing
    assert len(EigenCache(max_bytes=0)) == 0


def test_a_failed_computation_is_not_cached() -> None:
    cache = EigenCache()
    calls = []

    def failing() -> bytes:
        calls.append(1)
        raise ValueError("no")

    for _ in range(2):
        with pytest.raises(ValueError):
            cache.get_or_compute("k", failing)
    assert len(calls) == 2 and len(cache) == 0


def test_the_grid_key_is_the_exact_speeds() -> None:
    assert grid_key(np.linspace(0, 10, 3)) == grid_key(np.array([0.0, 5.0, 10.0]))
    assert grid_key(np.array([0.0, 5.0])) != grid_key(np.array([0.0, 5.0 + 1e-12]))


def test_bicycle_hit_is_the_miss_and_a_new_revision_is_not_served_stale(env: Env) -> None:
    c, h = env.client, env.h("designer")
    bid = c.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=h).json()["id"]
    url = f"/api/bicycles/{bid}/eigenvalues"
    first = c.get(url, params={"speeds": "0:10:11"}, headers=h)
    assert first.status_code == 200 and first.headers["content-type"] == "application/json"
    hits = _cache(env).hits
    again = c.get(url, params={"speeds": "0,1,2,3,4,5,6,7,8,9,10"}, headers=h)  # the same grid, spelled otherwise
    assert _cache(env).hits == hits + 1 and again.content == first.content
    assert c.get(url, params={"speeds": "0:10:6"}, headers=h).json()["speeds"] == [0, 2, 4, 6, 8, 10]
    # a new revision (shorter trail): the head's eigenvalues change, version 1 keeps its own
    assert c.put(f"/api/bicycles/{bid}", json={"base_version": 1, "document": _doc(c=0.05)}, headers=h).status_code == 200
    head = c.get(url, params={"speeds": "0:10:11"}, headers=h).json()
    assert head["weave_speed"] != pytest.approx(first.json()["weave_speed"])
    old = c.get(url, params={"speeds": "0:10:11", "version": 1}, headers=h)
    assert old.content == first.content
    assert c.get(url, params={"speeds": "0:10:11", "version": 3}, headers=h).json()["field"] == "version"


def test_cached_and_uncached_answers_are_the_same_bytes(env: Env) -> None:
    c, h = env.client, env.h("viewer")
    bid = c.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=env.h("designer")).json()["id"]
    url, params = f"/api/bicycles/{bid}/eigenvalues", {"speeds": "0:10:21"}
    cached = [c.get(url, params=params, headers=h).content for _ in range(2)]
    app = c.app
    kept, app.state.eigen_cache = app.state.eigen_cache, EigenCache(max_bytes=0)  # every request computes
    try:
        uncached = c.get(url, params=params, headers=h).content
        assert len(app.state.eigen_cache) == 0
    finally:
        app.state.eigen_cache = kept
    assert cached[0] == cached[1] == uncached and len(kept) == 1


def test_design_cache_follows_the_design_revision(env: Env) -> None:
    c, h = env.client, env.h("designer")
    bid = c.post("/api/bicycles", json={"document": BENCHMARK_DOC}, headers=h).json()["id"]
    body = {"name": "trail", "bicycle_id": bid, "changes": {"c": 0.07}, "dependent": ["IRyy", "IBxx", "IBxz", "IFyy", "zB"],
            "solve_at": 5.0}
    d = c.post("/api/designs", json=body, headers=h).json()
    url = f"/api/designs/{d['id']}/eigenvalues"
    v1 = c.get(url, params={"speeds": "1:6:6"}, headers=h)
    assert v1.status_code == 200 and c.get(url, params={"speeds": "1:6:6"}, headers=h).content == v1.content
    # a new plant revision and a new design revision on it (other trail): new numbers at the head
    c.put(f"/api/bicycles/{bid}", json={"base_version": 1, "document": _doc(mB=80.0)}, headers=h)
    save = {"changes": {"c": 0.05}, "dependent": body["dependent"], "solve_at": 5.0}
    assert c.put(f"/api/designs/{d['id']}", json={"base_version": 1, **save}, headers=h).status_code == 200
    v2 = c.get(url, params={"speeds": "1:6:6"}, headers=h)
    assert v2.status_code == 200 and v2.content != v1.content
    assert c.get(url, params={"speeds": "1:6:6", "version": 1}, headers=h).content == v1.content
    assert c.get(f"/api/designs/{d['id'] + 999}/eigenvalues", headers=h).json()["field"] == "design_id"
