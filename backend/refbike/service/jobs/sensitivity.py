"""The ``sensitivity`` job: normalised sensitivity of the open-loop weave eigenvalue to every parameter."""

from __future__ import annotations

from typing import Any

import numpy as np

from refbike.dynamics.modes import eigen_sweep
from refbike.dynamics.parameters import REQUIRED_NAMES, parameter_set_from_dict
from refbike.service.jobs.context import JobContext, JobFailed
from refbike.store import repositories as repo

__all__ = ["run", "bicycle_document"]


def bicycle_document(ctx: JobContext) -> tuple[dict[str, Any], int]:
    """The parameter document of the job's bicycle revision (``bicycle_id``, ``version``) and its version."""
    p = ctx.params
    with ctx.sessions() as db:
        rev = repo.bicycle_revision(db, p["bicycle_id"], p.get("version"))
        return dict(rev.document), rev.version


def _weave(values: dict[str, float], speeds: np.ndarray) -> np.ndarray:
    return eigen_sweep(parameter_set_from_dict({"parameters": values}), speeds, critical_speeds=False).modes["weave"]


def run(ctx: JobContext) -> dict[str, Any]:
    """p * d(weave eigenvalue)/dp of every parameter, by central differences."""
    doc, version = bicycle_document(ctx)
    params = parameter_set_from_dict(doc)
    speeds = np.asarray(ctx.params.get("speeds") or [1, 2, 3, 4, 5, 6], dtype=float)
    if speeds.size > 1 and np.any(np.diff(speeds) <= 0):
        raise JobFailed("speeds must be strictly increasing", "speeds")
    step = float(ctx.params.get("relative_step", 1e-3))
    base = dict(params.values)
    names = [n for n in REQUIRED_NAMES if n != "g"]
    out: dict[str, Any] = {}
    for i, name in enumerate(names):
        ctx.progress(i / len(names), f"parameter {name} ({i + 1}/{len(names)})")
        value = base[name]
        h = step * (abs(value) if value != 0 else 1.0)
        try:
            up = _weave({**base, name: value + h}, speeds)
            down = _weave({**base, name: value - h}, speeds)
        except ValueError:  # the perturbation left the valid range
            out[name] = None
            continue
        d = (up - down) / (2 * h) * (value if value != 0 else 1.0)
        out[name] = {"d_real": [None if np.isnan(z) else float(z.real) for z in d],
                     "d_imag": [None if np.isnan(z) else float(z.imag) for z in d]}
    ctx.progress(1.0, "done")
    return {"bicycle_id": ctx.params["bicycle_id"], "version": version, "speeds": speeds.tolist(),
            "weave": [None if np.isnan(z) else [float(z.real), float(z.imag)] for z in _weave(base, speeds)],
            "sensitivity": out, "normalisation": "p * d(lambda)/dp, 1/s per unit relative change"}
