"""CPU-heavy request work (eigen sweeps, parsing uploads) in worker threads, a few at a time.

Threads keep the event loop free, but CPU-bound threads share the GIL with it: forty sweeps at
once (the default thread pool) would leave ``/api/health`` a fortieth of the interpreter. Heavy
work therefore runs through a small limiter of its own (``HEAVY_THREADS`` at once per event loop);
the rest queue without holding a thread, and light requests keep their share.
"""

from __future__ import annotations

import asyncio
import functools
import weakref
from collections.abc import Callable
from typing import Any, TypeVar

import anyio.to_thread
from anyio import CapacityLimiter

__all__ = ["HEAVY_THREADS", "run_heavy"]

T = TypeVar("T")
#: heavy computations running at once per event loop (the machine's cores are shared with the loop)
HEAVY_THREADS = 1
_limiters: weakref.WeakKeyDictionary[asyncio.AbstractEventLoop, CapacityLimiter] = weakref.WeakKeyDictionary()


def _limiter() -> CapacityLimiter:
    loop = asyncio.get_running_loop()
    limiter = _limiters.get(loop)
    if limiter is None:
        limiter = _limiters[loop] = CapacityLimiter(HEAVY_THREADS)
    return limiter


async def run_heavy(fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """``fn(*args, **kwargs)`` in a worker thread, at most ``HEAVY_THREADS`` of them at once."""
    return await anyio.to_thread.run_sync(functools.partial(fn, *args, **kwargs), limiter=_limiter())
