"""A reference design solved without storing it: values, residual per speed, the design check, eigenvalues.

The feasibility shown is :func:`refbike.service.design_loading.check_design`, the very check a
saved design revision keeps, so what the preview shows is what saving stores.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from refbike.dynamics.controllers import SilController
from refbike.dynamics.errors import MatchingInfeasible
from refbike.dynamics.matching import RESIDUAL_SPEEDS, SPEED_CONDITIONS, solve_reference, suggest_dependent_sets
from refbike.dynamics.parameters import ParameterSet
from refbike.service.design_loading import check_design
from refbike.service.loop_eigen import loop_traces

__all__ = ["design_preview"]


def design_preview(plant: ParameterSet, changes: dict[str, float], dependent: list[str], solve_at: Any, speeds: np.ndarray,
                   sil: SilController, suggest: bool) -> dict[str, Any]:
    """The preview document of a design (see the module docstring); speeds in m/s."""
    out: dict[str, Any] = {"plant": {"name": plant.name, "values": dict(plant.values)}, "changes": changes,
                           "dependent": dependent, "solve_at": solve_at, "speeds": speeds.tolist()}
    try:
        solved = solve_reference(plant, changes, dependent, solve_at)
    except MatchingInfeasible as exc:
        out.update(status="infeasible", message=str(exc), failing=list(exc.failing), suggestions=list(exc.suggestions or []),
                   reference=None, residual=None, feasibility=None, eigen=loop_traces(plant, None, sil, speeds))
        return out
    resid = np.abs(np.asarray(solved.residual_per_speed, dtype=float))
    out.update(status="solved", message="", failing=[], residual=float(solved.residual),
               residual_per_speed={"speeds": RESIDUAL_SPEEDS.tolist(), "conditions": list(SPEED_CONDITIONS),
                                   "values": resid.tolist(), "max": resid.max(axis=1).tolist() if resid.size else []})
    if solved.varies_with_speed:
        grid = np.asarray(solved.speeds)
        out["reference"] = {"varies_with_speed": True, "values": {**plant.values, **solved.changed},
                            "per_speed": {"speeds": grid.tolist(), **{k: v.tolist() for k, v in solved.per_speed.items()}}}
    else:
        out["reference"] = {"varies_with_speed": False, "values": dict(solved.reference().values),
                            "dependent_values": dict(solved.values)}
    out["feasibility"] = check_design(solved)
    out["suggestions"] = suggest_dependent_sets(plant, changes, dependent) if suggest else []
    out["eigen"] = loop_traces(plant, solved, sil, speeds)
    return out
