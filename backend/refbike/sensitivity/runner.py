"""Evaluate a sample matrix in batches on a Dask cluster, with progress and cancel.

One code path for both deployments: :func:`open_client` connects to the scheduler named by the
caller or by ``REFBIKE_DASK_SCHEDULER`` (docker-compose's ``tcp://scheduler:8786``) and otherwise
starts a :class:`distributed.LocalCluster` of worker *processes* (one thread each, so the numpy
work of two batches really runs on two cores). :func:`evaluate_in_batches` then submits the same
batches to whichever client it gets.

:func:`shared_client` is what the service's jobs use: the same, except that the local cluster is
the process's one, started by the first job that needs it and kept for the next (a cluster's
start and its workers' first imports cost every job about 3 s and 5 s of CPU), until it has been
idle for :data:`SHARED_IDLE_S` or the process exits.
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import math
import os
import threading
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "SCHEDULER_ENV",
    "StudyCancelled",
    "Progress",
    "Cancelled",
    "open_client",
    "shared_client",
    "close_shared_clusters",
    "evaluate_in_batches",
]

#: environment variable naming a running scheduler, e.g. ``tcp://scheduler:8786``
SCHEDULER_ENV = "REFBIKE_DASK_SCHEDULER"

#: ``progress(fraction 0..1, message)``; may raise to abort (the service's ``JobContext.progress`` does)
Progress = Callable[[float, str], None]
#: returns True once the study should stop
Cancelled = Callable[[], bool]

# one BLAS thread per worker process: the batches are the parallelism
_WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

# Dask's nanny sets MALLOC_TRIM_THRESHOLD_=65536 in every worker it spawns (and in this process's
# environment, so later spawns inherit it). Any explicit glibc trim threshold switches off the
# dynamic mmap threshold, so every temporary array above 128 kB of a batch (stacked 4x4 plants
# over speeds and frequencies) becomes a fresh mmap/munmap with page faults on each touch: the
# evaluation ran ~2x slower on a worker than in-process (a quarter of it kernel time) and two
# workers faulting at once scaled badly. Our workers keep glibc's default unless the user set it.
_MALLOC_VAR = "MALLOC_TRIM_THRESHOLD_"
_USER_MALLOC = os.environ.get(_MALLOC_VAR)

# Housekeeping of an idle local cluster took 6 % of a core in the scheduler's process and 4-6 %
# in each worker (the statistical profiler sampling every 10 ms, a 20 ms event-loop tick, memory
# polls every 100 ms, system monitors every 500 ms). With two workers on two cores every bit of it
# is taken from the batches, and none of it is used here (no dashboard, batches far below any
# memory limit): with these settings it is ~1.5 % and ~0.7 %.
_QUIET_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
}


class StudyCancelled(Exception):
    """The cancel check returned True; the batches still queued were cancelled."""


def _no_progress(fraction: float, message: str) -> None:
    return None


def _never() -> bool:
    return False


@contextlib.contextmanager
def open_client(address: str | None = None, n_workers: int = 2) -> Iterator[Any]:
    """A Dask client for a configured scheduler, or for a local cluster of processes.

    Parameters
    ----------
    address : str, optional
        Scheduler address (``tcp://host:8786``). Defaults to ``$REFBIKE_DASK_SCHEDULER``; when
        neither is set a local cluster is started and shut down on exit.
    n_workers : int
        Worker processes of the local cluster (ignored for a remote scheduler).

    Yields
    ------
    distributed.Client
    """
    from distributed import Client, LocalCluster

    address = address or os.environ.get(SCHEDULER_ENV) or None
    if address:
        client = Client(address, timeout="10s")
        try:
            yield client
        finally:
            client.close()
        return
    if n_workers < 1:
        raise ValueError(f"n_workers: must be at least 1, got {n_workers}")
    import dask

    if _USER_MALLOC is None:
        os.environ.pop(_MALLOC_VAR, None)  # left by an earlier nanny of this process
    with dask.config.set({f"distributed.nanny.pre-spawn-environ.{_MALLOC_VAR}": _USER_MALLOC, **_QUIET_CONFIG}):
        cluster = LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.WARNING,
            env=_WORKER_ENV,
        )
    try:
        with dask.config.set(_QUIET_CONFIG):
            client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


#: s a shared local cluster stays up with no job using it
SHARED_IDLE_S = 300.0


class _Shared:
    """One local cluster of this process, its client, and how many callers hold it."""

    def __init__(self, n_workers: int) -> None:
        self.n_workers = n_workers
        self._stack = contextlib.ExitStack()
        self.client = self._stack.enter_context(open_client(None, n_workers))
        self.users = 0
        self.timer: threading.Timer | None = None

    def alive(self) -> bool:
        return str(getattr(self.client, "status", "")) == "running"

    def close(self) -> None:
        if self.timer is not None:
            self.timer.cancel()
            self.timer = None
        with contextlib.suppress(Exception):  # a cluster that died on its own closes with errors
            self._stack.close()


_SHARED: dict[int, _Shared] = {}
_SHARED_LOCK = threading.Lock()


def _close_if_idle(entry: _Shared) -> None:
    with _SHARED_LOCK:
        if entry.users > 0 or _SHARED.get(entry.n_workers) is not entry:
            return
        del _SHARED[entry.n_workers]
    entry.close()


@contextlib.contextmanager
def shared_client(address: str | None = None, n_workers: int = 2, idle_s: float | None = None) -> Iterator[Any]:
    """:func:`open_client`, with the local cluster kept between callers of this process.

    Parameters
    ----------
    address : str, optional
        A scheduler (or ``$REFBIKE_DASK_SCHEDULER``): connected to as by :func:`open_client`.
    n_workers : int
        Worker processes of the local cluster; callers asking for the same number share one.
    idle_s : float, optional
        s without a caller after which the local cluster is shut down (default
        :data:`SHARED_IDLE_S`). A cluster found dead (its scheduler gone) is started again.

    Yields
    ------
    distributed.Client
        Shared with other threads of the process: submit, wait on and cancel only your own futures.
    """
    address = address or os.environ.get(SCHEDULER_ENV) or None
    if address:
        with open_client(address, n_workers) as client:
            yield client
        return
    with _SHARED_LOCK:  # open_client refuses n_workers < 1
        entry = _SHARED.get(n_workers)
        if entry is not None and not entry.alive():
            del _SHARED[n_workers]
            entry.close()
            entry = None
        if entry is None:
            entry = _SHARED[n_workers] = _Shared(n_workers)
        entry.users += 1
        if entry.timer is not None:
            entry.timer.cancel()
            entry.timer = None
    try:
        yield entry.client
    finally:
        with _SHARED_LOCK:
            entry.users -= 1
            if entry.users == 0 and _SHARED.get(n_workers) is entry:
                entry.timer = threading.Timer(SHARED_IDLE_S if idle_s is None else idle_s, _close_if_idle, (entry,))
                entry.timer.daemon = True
                entry.timer.start()


@atexit.register
def close_shared_clusters() -> None:
    """Shut down every shared local cluster of this process (also run at exit)."""
    with _SHARED_LOCK:
        entries = list(_SHARED.values())
        _SHARED.clear()
    for entry in entries:
        entry.close()


_LAST_BATCH = 0.2  # size of the last batch relative to the first


def _batches(n_rows: int, batch_size: int, slots: int = 1) -> list[slice]:
    if batch_size < 1:
        raise ValueError(f"batch_size: must be at least 1, got {batch_size}")
    n = max(1, math.ceil(n_rows / batch_size))
    # a whole number of batches per worker thread, so no worker is left alone with the last one
    slots = max(1, int(slots))
    n = min(max(n_rows, 1), math.ceil(n / slots) * slots)
    # With two or more rounds, sizes fall linearly to a fifth of the first: workers take the next
    # batch as they finish one, so one that was held up (equal batches on this shared machine
    # took 0.11 to 0.24 s) is made up for by the other taking more of the small ones, and the
    # last batches, the one worker may finish alone, are small. Equal batches left one worker
    # idle for up to 0.3 s of a 1.9 s study.
    edges = np.linspace(0, n_rows, n + 1).round().astype(int)
    if n >= 2 * slots:
        weights = np.linspace(1.0, _LAST_BATCH, n)
        falling = (np.concatenate([[0.0], np.cumsum(weights)]) * (n_rows / weights.sum())).round().astype(int)
        if np.all(np.diff(falling) > 0):  # else too few rows to shape: equal batches
            edges = falling
    return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def evaluate_in_batches(
    fn: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    X: ArrayLike,
    client: Any,
    batch_size: int = 2000,
    progress: Progress | None = None,
    cancelled: Cancelled | None = None,
    span: tuple[float, float] = (0.0, 1.0),
    label: str = "batches",
    poll_seconds: float = 0.2,
) -> NDArray[np.float64]:
    """Evaluate ``fn`` on the rows of ``X`` in batches on ``client``'s workers.

    Parameters
    ----------
    fn : callable
        Picklable, maps an (k, d) block of rows to an (k, ...) array (e.g.
        ``functools.partial(metrics.evaluate, problem)``).
    X : array_like, shape (S, d)
    client : distributed.Client
    batch_size : int
        Rows per task on average; the number of batches is a multiple of the cluster's worker
        threads, and with two or more per thread their sizes fall from 5/3 to 1/3 of the mean.
    progress : callable, optional
        Called as ``progress(fraction, message)`` after each finished batch, with the fraction
        mapped into ``span`` (so several studies can share one progress bar).
    cancelled : callable, optional
        Polled every ``poll_seconds`` s; when it returns True the queued batches are cancelled
        and :class:`StudyCancelled` is raised.
    span : (float, float)
        Progress range this call covers.
    label : str
        Word used in progress messages.
    poll_seconds : float
        s.

    Returns
    -------
    ndarray, shape (S, ...)
        ``fn``'s rows in the order of ``X``.
    """
    from distributed import wait

    progress = progress or _no_progress
    cancelled = cancelled or _never
    X = np.asarray(X, dtype=float)
    try:
        slots = sum(client.nthreads().values())
    except Exception:  # a client without workers yet, or a stand-in: plain batch size
        slots = 1
    parts = _batches(X.shape[0], batch_size, slots)
    lo, hi = span
    if cancelled():
        raise StudyCancelled()
    # one graph for all batches, and one gather per wake-up: a submit and a result() per batch
    # cost the scheduler's process ~6 ms of CPU per batch, taken from a worker when two workers
    # fill two cores; this is a third of that
    futures = client.map(fn, [X[s] for s in parts], pure=False)
    index = {f.key: i for i, f in enumerate(futures)}
    results: list[Any] = [None] * len(parts)
    pending = set(futures)
    try:
        while pending:
            try:
                with client.as_current():  # wait() takes the default client: in a job worker running
                    # a diagnosis beside a study that is the other thread's, on another event loop
                    done, pending = wait(pending, timeout=poll_seconds, return_when="FIRST_COMPLETED")
            except TimeoutError:
                done = set()
            if done:
                done_list = list(done)
                for fut, value in zip(done_list, client.gather(done_list)):  # re-raises a worker's exception
                    results[index[fut.key]] = value
            if done:
                finished = len(parts) - len(pending)
                rows = sum(p.stop - p.start for p, r in zip(parts, results) if r is not None)
                progress(lo + (hi - lo) * rows / max(X.shape[0], 1), f"{label}: {finished}/{len(parts)}")
            if pending and cancelled():
                raise StudyCancelled()
    except BaseException:
        client.cancel(list(pending))
        raise
    return np.concatenate(results, axis=0)
