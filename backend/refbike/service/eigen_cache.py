"""Eigenvalue documents of immutable revisions, kept serialised in a bounded LRU cache.

A bicycle or design revision never changes once stored (an edit is a new revision with a new id,
and a design revision names the one plant revision it was solved against), so the eigenvalues of
``(revision id, speed grid)`` are a pure function of the key and may be served from memory. The
route still looks the revision up in the database on every request (the head may have moved, the
caller's access is checked), only the sweep and its serialisation are skipped.

Each application (``create_app``) has its own cache in ``app.state.eigen_cache``: ids are only
unique within one database, and a process serves one database (tests build many apps, one per
database). The cache holds the response body as bytes: a hit costs a dict lookup, not a sweep (~2.5 ms at
101 speeds), a validation through the response model and a ``json.dumps`` of ~25 kB. It is
bounded by total size (default 32 MiB per process) and evicts the least recently used entry.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import Any

import numpy as np
from fastapi.responses import Response

from refbike.service.encoding import render_json
from refbike.service.heavy import run_heavy
from refbike.service.schemas import EigenOut

__all__ = ["EigenCache", "grid_key", "render_json", "eigen_response"]


def grid_key(speeds: np.ndarray) -> bytes:
    """The speed grid as exact float64 bytes: ``0:10:3``, ``0,5,10`` and ``-0,5,10`` are the same key."""
    return (np.ascontiguousarray(speeds, dtype=np.float64) + 0.0).tobytes()  # + 0.0 turns -0.0 into 0.0


class EigenCache:
    """A thread-safe LRU of response bodies, bounded by their total size in bytes."""

    def __init__(self, max_bytes: int = 32 * 1024 * 1024) -> None:
        self.max_bytes = max_bytes
        self._entries: OrderedDict[Hashable, bytes] = OrderedDict()
        self._size = 0
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._entries)

    @property
    def size(self) -> int:
        return self._size

    def get(self, key: Hashable) -> bytes | None:
        with self._lock:
            body = self._entries.get(key)
            if body is None:
                self.misses += 1
                return None
            self._entries.move_to_end(key)
            self.hits += 1
            return body

    def put(self, key: Hashable, body: bytes) -> None:
        if len(body) > self.max_bytes:  # (also: max_bytes 0 keeps nothing)
            return
        with self._lock:
            old = self._entries.pop(key, None)
            if old is not None:
                self._size -= len(old)
            self._entries[key] = body
            self._size += len(body)
            while self._size > self.max_bytes:
                _, evicted = self._entries.popitem(last=False)
                self._size -= len(evicted)

    def get_or_compute(self, key: Hashable, compute: Callable[[], bytes]) -> bytes:
        """The cached body of ``key``, else ``compute()`` stored (an exception is not cached)."""
        body = self.get(key)
        if body is None:
            body = compute()
            self.put(key, body)
        return body

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()
            self._size = 0
            self.hits = self.misses = 0


async def eigen_response(cache: EigenCache, key: tuple, speeds: np.ndarray,
                         compute_doc: Callable[[], dict[str, Any]]) -> Response:
    """The JSON response of an eigenvalue route, from the cache or computed, validated and stored.

    ``key`` names the immutable revision (kind, parent id, version, revision id); the speed grid is
    added to it.
    ``compute_doc`` returns the ``EigenOut`` document; it is validated and dumped as the route's
    response model would be, so a hit answers the very bytes a miss does.
    """
    def compute() -> bytes:
        return render_json(EigenOut.model_validate(compute_doc()).model_dump(mode="json"))

    full_key = (*key, grid_key(speeds))
    body = cache.get(full_key)  # a hit is a dict lookup: answered on the event loop
    if body is None:
        # a sweep is up to MAX_SPEEDS eigenproblems (~1 s): off the event loop, so other requests go on
        body = await run_heavy(compute)
        cache.put(full_key, body)
    return Response(body, media_type="application/json")
