"""Theory of a stored design for the pages: eigenvalues and Bode gains with matching off and on, gains."""

from __future__ import annotations

from typing import Any

import numpy as np

from refbike.dynamics.closed_loop import frequency_response, off_loop, on_loop, reference_loop
from refbike.dynamics.controllers import ModelMatching, SilController
from refbike.dynamics.gain_table import build_gain_table
from refbike.service.design_loading import LoadedDesign
from refbike.service.encoding import finite_or_none
from refbike.service.errors import Invalid
from refbike.service.loop_eigen import eigen_traces

__all__ = ["theory", "tabulated_gains"]


def theory(design: LoadedDesign, sil: SilController, speeds: np.ndarray, bode_speed: float,
           frequencies_hz: np.ndarray) -> dict[str, Any]:
    """Eigenvalues over ``speeds`` (m/s) and Bode gains at ``bode_speed`` over ``frequencies_hz`` of the loops
    off (plant + SIL), on (plant + matching + SIL) and reference + SIL."""
    plant, solved = design.plant, design.solved
    loops = {"off": off_loop(plant, sil), "on": on_loop(plant, solved, sil), "reference_sil": reference_loop(solved, sil)}
    bode = {}
    for name, loop in loops.items():
        fr = frequency_response(loop, bode_speed, frequencies_hz)
        bode[name] = {"lean_rate_db": fr.gain_db["lean_rate"].tolist(), "fork_angle_db": fr.gain_db["fork_angle"].tolist(),
                      "lean_rate_phase_deg": fr.phase_deg["lean_rate"].tolist(),
                      "fork_angle_phase_deg": fr.phase_deg["fork_angle"].tolist()}
    return {"design_id": design.revision.design_id, "version": design.revision.version,
            "sil": {"v_avg": sil.v_avg, "k_low": sil.k_low, "k_high": sil.k_high},
            "eigen": {"speeds": speeds.tolist(), **{n: eigen_traces(loop, speeds) for n, loop in loops.items()}},
            "bode": {"speed": bode_speed, "frequencies_hz": frequencies_hz.tolist(), **bode}}


def tabulated_gains(design: LoadedDesign, sil: SilController, v_min: float, v_max: float, tolerance: float) -> dict[str, Any]:
    """Model-matching + SIL gains tabulated over ``v_min``..``v_max`` (m/s), the grid refined to ``tolerance``.

    Raises
    ------
    Invalid
        For ``v_max <= v_min`` or a table the builder refuses.
    """
    if v_max <= v_min:
        raise Invalid(f"v_max ({v_max}) must exceed v_min ({v_min})", "v_max")
    try:
        table = build_gain_table(design.plant, ModelMatching(design.plant, design.solved, sil), v_min, v_max, tolerance)
    except ValueError as exc:
        raise Invalid(str(exc), "tolerance", "Gain table refused") from None
    doc = table.to_dict()
    bound = doc.get("weave_error_bound")
    doc["weave_error_bound"] = finite_or_none(float(bound)) if bound is not None else None
    return {"design_id": design.revision.design_id, "design_version": design.revision.version, **doc}
