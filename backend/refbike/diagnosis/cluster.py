"""The diagnosis's independent fits as Dask tasks, on the cluster the sensitivity studies use.

:class:`DaskRunner` is the :class:`~refbike.diagnosis.search.FitRunner` of a
``distributed.Client``: the setting and the observations go to every worker once, each stage's
fits are submitted together, progress comes from the finished tasks and a cancel cancels the
tasks still queued. The caller opens the client as the sensitivity studies do
(:func:`refbike.sensitivity.runner.open_client`: the scheduler of ``REFBIKE_DASK_SCHEDULER``
when configured, else a local cluster of worker processes) and passes it to
:func:`~refbike.diagnosis.report.diagnose`. The report is the one it gives in-process: each task
is a pure function of its arguments.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from .observations import Observations
from .predict import Setting
from .search import Cancelled, Pending, Progress, Task, task_cost

__all__ = ["DaskRunner"]


def _call(fn: Task, setting: Setting, obs: Observations, *task: Any) -> Any:
    return fn(setting, obs, *task)


class DaskRunner:
    """Runs each stage's fits as tasks on a Dask cluster.

    Parameters
    ----------
    client : distributed.Client
    setting : Setting
    obs : Observations
    progress : callable(fraction, message), optional
        Called after each finished task (and at each stage of the search).
    cancelled : callable() -> bool, optional
        Polled every ``poll_seconds`` while tasks run.
    poll_seconds : float
        s.
    """

    def __init__(self, client: Any, setting: Setting, obs: Observations, progress: Progress | None = None,
                 cancelled: Callable[[], bool] | None = None, poll_seconds: float = 0.2) -> None:
        self.client = client
        self._progress, self._cancelled, self._poll = progress, cancelled, poll_seconds
        # once to every worker: the observations hold every window's samples
        self._data = client.scatter([setting, obs], broadcast=True, hash=False)
        self._submitted: list[Any] = []

    def step(self, fraction: float, message: str) -> None:
        if self._cancelled is not None and self._cancelled():
            raise Cancelled("diagnosis cancelled")
        if self._progress is not None:
            self._progress(fraction, message)

    def map(self, fn: Task, tasks: Sequence[tuple[Any, ...]], labels: Sequence[str],
            span: tuple[float, float]) -> list[Any]:

        if not tasks:
            return []
        self.step(span[0], labels[0])
        # the longest first (higher priority runs earlier), so no worker is left alone with one at the end
        futures = [self.client.submit(_call, fn, *self._data, *task, pure=False, priority=round(10 * task_cost(task)))
                   for task in tasks]
        index = {f.key: i for i, f in enumerate(futures)}
        results: list[Any] = [None] * len(futures)
        pending = set(futures)
        lo, hi = span
        try:
            while pending:
                done, pending = self._wait(pending)
                done_list = list(done)
                for fut, value in zip(done_list, self.client.gather(done_list)):  # re-raises a task's exception
                    results[index[fut.key]] = value
                for fut in done_list:
                    finished = len(futures) - len(pending)
                    self.step(lo + (hi - lo) * finished / len(futures), f"{labels[index[fut.key]]} ({finished}/{len(futures)})")
                if pending and self._cancelled is not None and self._cancelled():
                    raise Cancelled("diagnosis cancelled")
        except BaseException:
            self.client.cancel(list(pending))
            raise
        return results

    def _wait(self, futures: set[Any]) -> tuple[set[Any], set[Any]]:
        """``(done, pending)`` of ``futures`` after at most one poll interval (at least one done,
        unless the interval passed)."""
        from distributed import wait

        try:
            with self.client.as_current():  # wait() takes the default client: in a job worker running
                # a diagnosis beside a study that is the other thread's, on another event loop
                done, pending = wait(futures, timeout=self._poll, return_when="FIRST_COMPLETED")
        except TimeoutError:
            return set(), set(futures)
        return set(done), set(pending)

    def submit(self, fn: Task, task: tuple[Any, ...]) -> Pending:
        # ahead of every fit of the stages that follow: it is the long one they overlap with
        future = self.client.submit(_call, fn, *self._data, *task, pure=False, priority=10_000)
        self._submitted.append(future)
        return _Submitted(self, future)

    def close(self) -> None:
        """Let the workers drop the scattered data (and any submitted task still running)."""
        self.client.cancel([*self._submitted, *self._data])


class _Submitted:
    """A task of :meth:`DaskRunner.submit`: its result polls for a cancel while it waits."""

    def __init__(self, runner: DaskRunner, future: Any) -> None:
        self._runner, self._future = runner, future

    def result(self) -> Any:

        try:
            while not self._future.done():
                if self._runner._cancelled is not None and self._runner._cancelled():
                    raise Cancelled("diagnosis cancelled")
                self._runner._wait({self._future})
            return self._future.result()
        except BaseException:
            self.cancel()
            raise

    def cancel(self) -> None:
        self._runner.client.cancel([self._future])

