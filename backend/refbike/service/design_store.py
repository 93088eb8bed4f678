"""Reference designs on save: solved against their plant revision and checked, the fields a revision keeps.

An infeasible matching is stored too (status ``infeasible`` with the failing conditions and the
dependent sets that would work), since a designer learns from it. Feasibility is the one design
check, :func:`refbike.service.design_loading.check_design`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from refbike.dynamics.errors import MatchingInfeasible
from refbike.dynamics.matching import solve_reference
from refbike.dynamics.parameters import ParameterSet, parameter_set_from_dict
from refbike.dynamics.whipple import state_space
from refbike.service.design_loading import check_design, plant_of
from refbike.service.errors import Invalid
from refbike.store import repositories as repo
from refbike.store.models import DesignRevision

__all__ = ["solve_design", "design_fields", "restored_fields", "reference_system"]


def solve_design(plant: ParameterSet, changes: dict[str, float], dependent: list[str], solve_at: Any) -> dict[str, Any]:
    """Solve a reference design; the solver's fields of a design revision (``suggestions`` when infeasible)."""
    try:
        solved = solve_reference(plant, changes, dependent, solve_at)
    except MatchingInfeasible as exc:
        return {"status": "infeasible", "reference": None, "dependent_values": None, "residual": None, "feasible": None,
                "violations": [str(exc)] + [f"condition {c} not met" for c in exc.failing],
                "suggestions": exc.suggestions}
    if solved.varies_with_speed:
        grid = solved.speeds if solved.speeds is not None else np.array([])
        dep_values = {"speeds": grid.tolist(), **{k: v.tolist() for k, v in solved.per_speed.items()}}
        base = plant.with_values(changes, name=f"reference of {plant.name}")
        reference = {"varies_with_speed": True, "base": base.to_dict(), "per_speed": dep_values}
    else:
        reference = solved.reference().to_dict()
        dep_values = dict(solved.values)
    check = check_design(solved)
    return {"status": "solved", "reference": reference, "dependent_values": dep_values, "residual": float(solved.residual),
            "feasible": check["feasible"], "violations": [v["line"] for v in check["violations"]]}


def design_fields(db: Session, bicycle_id: int, plant_version: int | None, changes: dict[str, float], dependent: list[str],
                  solve_at: Any, message: str) -> dict[str, Any]:
    """The fields of a new design revision: the plant revision it is tied to and the solver's outcome."""
    plant_rev = repo.bicycle_revision(db, bicycle_id, plant_version)
    plant = parameter_set_from_dict(plant_rev.document)
    solved = solve_design(plant, dict(changes), list(dependent), solve_at)
    suggestions = solved.pop("suggestions", None)
    if suggestions:
        solved["violations"] = list(solved["violations"]) + [{"suggested_dependent_sets": suggestions}]
    return {"plant_revision_id": plant_rev.id, "changes": dict(changes), "dependent": list(dependent),
            "solve_at": solve_at, "message": message, **solved}


def restored_fields(old: DesignRevision, message: str) -> dict[str, Any]:
    """The fields of a revision that brings ``old`` back (its stored solution kept as it was)."""
    fields = {c: getattr(old, c) for c in ("plant_revision_id", "changes", "dependent", "solve_at", "status", "reference",
                                           "dependent_values", "residual", "feasible", "violations")}
    fields.update(message=message or f"restored version {old.version}", restored_from=old.version)
    return fields


def reference_system(rev: DesignRevision) -> Callable[[np.ndarray], np.ndarray]:
    """A speeds -> A(v) callable of the stored reference (an ``each_speed`` one is re-solved per speed).

    Raises
    ------
    Invalid
        For a revision with no solved reference (field ``status``).
    """
    if rev.reference is None:
        raise Invalid("this design has no solved reference (the matching was infeasible)", "status", "Computation refused")
    if not rev.reference.get("varies_with_speed"):
        ref = parameter_set_from_dict(rev.reference)
        return lambda speeds: state_space(ref, speeds)[0]
    solved = solve_reference(plant_of(rev), rev.changes, rev.dependent, "each_speed")

    def system(speeds: np.ndarray) -> np.ndarray:
        return state_space(solved.reference_values(speeds), speeds)[0]

    return system
