"""Background jobs: one module per kind, an explicit registry, worker threads that run them.

- :mod:`~refbike.service.jobs.context`: what a job's code sees (:class:`JobContext`) and raises;
- one module per kind (``sensitivity``, ``match_sensitivity``, ``push``, ``analysis``,
  ``diagnosis``, ``record``), each a ``run(ctx)`` over the service layer;
- :mod:`~refbike.service.jobs.registry`: :data:`JOB_KINDS`, kind name -> code;
- :mod:`~refbike.service.jobs.worker`: :func:`run_one` and :class:`Worker`;
- ``python -m refbike.service.jobs`` (:mod:`~refbike.service.jobs.__main__`): a worker process.

Submitting, cancelling and stopping jobs is the service layer's :mod:`refbike.service.job_queue`.
"""

from refbike.service.jobs.context import JobCancelled, JobContext, JobFailed, JobFunction
from refbike.service.jobs.registry import JOB_KINDS
from refbike.service.jobs.worker import Worker, run_one

__all__ = ["JOB_KINDS", "JobContext", "JobCancelled", "JobFailed", "JobFunction", "Worker", "run_one"]
