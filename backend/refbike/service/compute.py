"""The numerics the routes and jobs call: parameter sets from documents, design solving, eigenvalues.

Thin glue over :mod:`refbike.dynamics`; it turns its typed values into JSON-ready dicts.
"""

from __future__ import annotations

import hashlib
import json
import math
from typing import Any

import numpy as np

from refbike.dynamics.errors import MatchingInfeasible, ParameterError
from refbike.dynamics.matching import solve_reference
from refbike.dynamics.modes import eigen_sweep
from refbike.dynamics.parameters import ParameterSet, parameter_set_from_dict
from refbike.dynamics.closed_loop import reference_loop
from refbike.dynamics.controllers import THESIS_SIL, ModelMatching, SilController
from refbike.dynamics.gain_table import GainSchedule, build_gain_table
from refbike.dynamics.safety import SafetyReport, check_gain_table
from refbike.dynamics.whipple import state_space

__all__ = ["parse_document", "parse_speeds", "solve_design", "design_reference_system", "eigen_doc", "gain_table_hash", "csv_text",
           "c_header", "LAB_SIL", "design_matching", "gain_table_for_design", "push_gate"]

#: the SIL controller the lab's firmware runs
LAB_SIL = THESIS_SIL

MAX_SPEEDS = 2000


def parse_document(doc: dict[str, Any]) -> tuple[ParameterSet, dict[str, Any]]:
    """Validate a contract document; returns the set and its normalised document."""
    clean = {k: v for k, v in doc.items() if v is not None}
    params = parameter_set_from_dict(clean)
    return params, params.to_dict()


def parse_speeds(text: str) -> np.ndarray:
    """``START:STOP:N`` (as the CLI) or a comma-separated list, m/s."""
    try:
        if ":" in text:
            start, stop, n = text.split(":")
            num = int(n)
            if not 1 <= num <= MAX_SPEEDS:
                raise ParameterError("speeds", f"N must be in 1..{MAX_SPEEDS}, got {num}")
            speeds = np.linspace(float(start), float(stop), num)
        else:
            speeds = np.array([float(s) for s in text.split(",") if s.strip()])
    except ValueError as exc:
        if isinstance(exc, ParameterError):
            raise
        raise ParameterError("speeds", f"must be START:STOP:N or a comma-separated list of m/s, got {text!r}") from None
    if speeds.size == 0 or speeds.size > MAX_SPEEDS:
        raise ParameterError("speeds", f"give 1..{MAX_SPEEDS} speeds")
    if not np.all(np.isfinite(speeds)) or np.any(np.abs(speeds) > 100):
        raise ParameterError("speeds", "speeds must be finite and within +/-100 m/s")
    if speeds.size > 1 and np.any(np.diff(speeds) <= 0):
        raise ParameterError("speeds", "must be strictly increasing")
    return speeds


def _feasibility(values: dict[str, float]) -> tuple[bool | None, list[str]]:
    try:
        from refbike.dynamics.feasibility import check_feasibility
    except ImportError:  # pragma: no cover - the dynamics core ships it
        return None, []
    report = check_feasibility(values)
    return bool(report.feasible), report.messages()


def solve_design(plant: ParameterSet, changes: dict[str, float], dependent: list[str], solve_at: Any) -> dict[str, Any]:
    """Solve a reference design; the stored fields of a design revision.

    An infeasible matching is stored too (status ``infeasible`` with the failing conditions and the
    dependent sets that would work), since a designer learns from it.
    """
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
        worst: list[str] = []
        feasible: bool | None = True
        for i in range(len(grid)):
            ok, msgs = _feasibility({**base.values, **{k: float(v[i]) for k, v in solved.per_speed.items()}})
            if ok is False:
                feasible = False
                worst.extend(f"at {grid[i]:g} m/s: {m}" for m in msgs)
        violations = worst[:50]
    else:
        ref = solved.reference()
        reference = ref.to_dict()
        dep_values = dict(solved.values)
        feasible, violations = _feasibility(dict(ref.values))
    return {"status": "solved", "reference": reference, "dependent_values": dep_values,
            "residual": float(solved.residual), "feasible": feasible, "violations": violations}


def design_reference_system(plant: ParameterSet, rev_fields: dict[str, Any]):
    """A speeds -> A(v) callable for the stored reference (each_speed re-solves per speed)."""
    reference = rev_fields["reference"]
    if reference is None:
        raise ParameterError("status", "this design has no solved reference (the matching was infeasible)")
    if not reference.get("varies_with_speed"):
        ref = parameter_set_from_dict(reference)
        return lambda speeds: state_space(ref, speeds)[0]
    solved = solve_reference(plant, rev_fields["changes"], rev_fields["dependent"], "each_speed")

    def system(speeds: np.ndarray) -> np.ndarray:
        values = solved.reference_values(speeds)
        return state_space(values, speeds)[0]

    return system


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def eigen_doc(system: Any, speeds: np.ndarray) -> dict[str, Any]:
    """The contract's ``refbike eig`` document for a system or parameter set."""
    sweep = eigen_sweep(system, speeds)
    eigs = [[[float(z.real), float(z.imag)] for z in row] for row in sweep.eigenvalues]
    return {"speeds": [float(v) for v in sweep.speeds], "eigenvalues": eigs,
            "modes": {name: sweep.mode_pairs(name) for name in ("weave", "capsize", "castor")},
            "weave_speed": _finite(sweep.weave_speed), "capsize_speed": _finite(sweep.capsize_speed)}


def gain_table_hash(speeds: list[float], F_total: list[list[float]], G: list[list[float]]) -> str:
    """sha256 of the canonical JSON of the numbers (exactly as given)."""
    canon = json.dumps({"speeds": speeds, "F_total": F_total, "G": G}, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(canon.encode()).hexdigest()


def csv_text(speeds: list[float], F_total: list[list[float]], G: list[list[float]]) -> str:
    lines = ["speed_mps,f1,f2,f3,f4,g1,g2"]
    for v, f, g in zip(speeds, F_total, G):
        lines.append(",".join(repr(float(x)) for x in (v, *f, *g)))
    return "\n".join(lines) + "\n"


def c_header(name: str, content_hash: str, speeds: list[float], F_total: list[list[float]], G: list[list[float]]) -> str:
    """A C header the firmware can include: rows of {speed, f1..f4, g1, g2} as float."""
    safe = "".join(c if c.isalnum() else "_" for c in name)[:60] or "table"
    n = len(speeds)

    def lit(x: float) -> str:
        return f"{float(x):.9g}f" if ("e" in f"{float(x):.9g}" or "." in f"{float(x):.9g}") else f"{float(x):.9g}.0f"

    rows = ",\n".join("    {" + ", ".join(lit(x) for x in (v, *f, *g)) + "}" for v, f, g in zip(speeds, F_total, G))
    return (
        f"/* RefBike gain table \"{name.replace('*/', '* /')}\"\n"
        f" * sha256 {content_hash}\n"
        " * row: speed (m/s), f1..f4 (F_total on [phi, delta, phidot, deltadot]), g1, g2\n"
        " * generated by RefBike; do not edit */\n"
        "#ifndef REFBIKE_GAIN_TABLE_H\n#define REFBIKE_GAIN_TABLE_H\n\n"
        f"#define REFBIKE_GAIN_TABLE_ROWS {n}\n"
        f"#define REFBIKE_GAIN_TABLE_SHA256 \"{content_hash}\"\n"
        f"/* {safe} */\n"
        f"static const float refbike_gain_table[REFBIKE_GAIN_TABLE_ROWS][7] = {{\n{rows}\n}};\n\n#endif\n"
    )


def design_matching(plant: ParameterSet, rev_fields: dict[str, Any], sil: SilController = LAB_SIL) -> ModelMatching:
    """The model-matching controller (with SIL) of a stored design, designed from its plant."""
    solved = solve_reference(plant, rev_fields["changes"], rev_fields["dependent"], rev_fields["solve_at"])
    return ModelMatching(plant, solved, sil)


def gain_table_for_design(plant: ParameterSet, rev_fields: dict[str, Any], v_min: float, v_max: float, tolerance: float,
                          sil: SilController = LAB_SIL) -> GainSchedule:
    """A firmware table of a design, its grid refined until the weave is within ``tolerance``."""
    return build_gain_table(plant, design_matching(plant, rev_fields, sil), v_min, v_max, tolerance)


def push_gate(plant: ParameterSet, rev_fields: dict[str, Any], speeds: list[float], F_total: list[list[float]],
              G: list[list[float]], sil: SilController = LAB_SIL) -> SafetyReport:
    """The safety gate for a stored table against the behaviour its design intends (reference + SIL)."""
    controller = design_matching(plant, rev_fields, sil)
    table = GainSchedule(np.asarray(speeds, dtype=float), np.asarray(F_total, dtype=float), np.asarray(G, dtype=float))
    return check_gain_table(plant, table, reference_loop(controller.reference, sil))
