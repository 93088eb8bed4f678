"""Stored designs as the numerics need them: plant, solved reference, and the one design check.

A design revision names one immutable plant revision and its matching (changed values, dependent
parameters, where it was solved); :func:`load_design` turns it into the plant and the solved
reference that the theory plots, the gain tables, the push gate and the diagnosis use.
:func:`check_design` is the one feasibility check of a solved reference, used by the saved design
and by the design preview alike, so the preview never disagrees with what is saved.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from refbike.dynamics.errors import MatchingInfeasible
from refbike.dynamics.feasibility import check_feasibility
from refbike.dynamics.matching import SolvedReference, solve_reference
from refbike.dynamics.parameters import ParameterSet, parameter_set_from_dict
from refbike.service.errors import Invalid
from refbike.store import repositories as repo
from refbike.store.models import DesignRevision

__all__ = ["MAX_VIOLATIONS", "LoadedDesign", "plant_of", "matching_of", "load_design", "load_revision", "solve_revision",
           "check_design"]

#: violations a design check reports at most (the first ones over speed)
MAX_VIOLATIONS = 50


@dataclass(frozen=True)
class LoadedDesign:
    """A stored design revision with its plant and its solved reference."""

    revision: DesignRevision
    plant: ParameterSet
    solved: SolvedReference


def plant_of(rev: DesignRevision) -> ParameterSet:
    """The plant (measured bicycle) a design revision was solved against."""
    return parameter_set_from_dict(rev.plant_revision.document)


def matching_of(rev: DesignRevision) -> dict[str, Any]:
    """The matching of a revision as the experiment manifest states it (``changed``, ``dependent``, ``solve_at``)."""
    return {"changed": dict(rev.changes), "dependent": list(rev.dependent), "solve_at": rev.solve_at}


def solve_revision(rev: DesignRevision, field: str = "design_id") -> LoadedDesign:
    """Re-solve a stored revision's reference against its plant.

    Raises
    ------
    Invalid
        ``Design not matchable`` when the matching is infeasible (``field`` names the request field).
    """
    plant = plant_of(rev)
    try:
        solved = solve_reference(plant, dict(rev.changes), list(rev.dependent), rev.solve_at)
    except MatchingInfeasible as exc:
        raise Invalid(f"design {rev.design_id} has no solved reference: {exc}", field, "Design not matchable") from None
    return LoadedDesign(rev, plant, solved)


def load_revision(db: Session, design_id: int, version: int | None = None) -> DesignRevision:
    """A design revision (the head when ``version`` is None); :class:`NotFound` when missing."""
    return repo.design_revision(db, design_id, version)


def load_design(db: Session, design_id: int, version: int | None = None) -> LoadedDesign:
    """A design revision with its plant and solved reference (see :func:`solve_revision`)."""
    return solve_revision(load_revision(db, design_id, version))


def check_design(solved: SolvedReference) -> dict[str, Any]:
    """The feasibility of a solved reference: at every speed of its grid when it varies with speed.

    Returns
    -------
    dict
        ``feasible`` (bool), ``checked`` and ``skipped`` (constraint names), ``violations`` (at most
        :data:`MAX_VIOLATIONS`, in order of speed, each ``{"constraint", "margin", "message", "speed",
        "line"}`` with ``speed`` in m/s or ``None`` for a constant reference, and ``line`` the sentence
        a saved design revision keeps).
    """
    base = {**solved.plant.values, **solved.changed}
    if solved.varies_with_speed:
        grid = np.asarray(solved.speeds if solved.speeds is not None else [], dtype=float)
        points = [(float(v), {**base, **{k: float(x[i]) for k, x in solved.per_speed.items()}}) for i, v in enumerate(grid)]
    else:
        points = [(None, {**base, **{k: float(x) for k, x in solved.values.items()}})]
    out: dict[str, Any] = {"feasible": True, "checked": [], "skipped": [], "violations": []}
    for speed, values in points:
        rep = check_feasibility(values)
        out["checked"], out["skipped"] = rep.checked, rep.skipped
        out["feasible"] = out["feasible"] and bool(rep.feasible)
        prefix = "" if speed is None else f"at {speed:g} m/s: "
        out["violations"] += [{"constraint": x.constraint, "margin": float(x.margin), "message": prefix + x.message,
                               "speed": speed, "line": f"{prefix}{x.constraint}: {x.message}"} for x in rep.violations]
    out["violations"] = out["violations"][:MAX_VIOLATIONS]
    return out
