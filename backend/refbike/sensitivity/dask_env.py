"""The local cluster's Dask settings as environment variables, for ``dask scheduler``/``dask worker``
processes started outside Python (``docker-compose.yml``, ``scripts/stack-smoke.sh``).

``python -m refbike.sensitivity.dask_env`` prints them as ``NAME=value`` lines (for ``env``); the
compose file lists the same (a test compares them). Workers run with ``--no-nanny``: a nanny would set
``MALLOC_TRIM_THRESHOLD_`` in its worker, which the local cluster avoids (see ``runner``).
"""

from __future__ import annotations

from refbike.sensitivity.runner import _QUIET_CONFIG, _WORKER_ENV

__all__ = ["dask_environment"]


def _variable(key: str) -> str:
    return "DASK_" + "__".join(part.replace("-", "_").upper() for part in key.split("."))


def dask_environment() -> dict[str, str]:
    """``DASK_*`` variables of the quiet housekeeping settings, plus one BLAS thread per process."""
    env = {_variable(k): str(v) for k, v in _QUIET_CONFIG.items()}
    env.update(_WORKER_ENV)
    return dict(sorted(env.items()))


if __name__ == "__main__":
    for name, value in dask_environment().items():
        print(f"{name}={value}")
