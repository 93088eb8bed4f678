"""Eigenvalues of the loops the plots draw: plant, reference, matching off (SIL) and on."""

from __future__ import annotations

from typing import Any

import numpy as np

from refbike.dynamics.closed_loop import off_loop, on_loop, reference_loop
from refbike.dynamics.controllers import SilController
from refbike.dynamics.matching import SolvedReference
from refbike.dynamics.modes import eigen_sweep
from refbike.dynamics.parameters import ParameterSet

__all__ = ["NO_SIL", "pairs", "eigen_traces", "loop_traces"]

#: no steer-into-lean controller
NO_SIL = SilController(0.0, 0.0, 0.0)


def pairs(z: np.ndarray) -> list[list[float | None]]:
    """Complex values as ``[re, im]`` pairs (``[None, None]`` where missing)."""
    return [[None, None] if not np.isfinite(x) else [float(x.real), float(x.imag)] for x in z]


def eigen_traces(system: Any, speeds: np.ndarray) -> dict[str, Any]:
    """Tracked eigenvalues as real and imaginary parts per speed (1/s), the mode of each track (weave,
    capsize, castor or other, Meijaard et al. 2007), the labelled weave, and the weave and capsize
    critical speeds (m/s; None where the grid does not bracket them)."""
    sweep = eigen_sweep(system, speeds, critical_speeds=True)
    eig = np.asarray(sweep.eigenvalues)
    return {"real": eig.real.tolist(), "imag": eig.imag.tolist(), "labels": list(sweep.labels),
            "weave": pairs(np.asarray(sweep.modes["weave"])),
            "weave_speed": _finite(sweep.weave_speed), "capsize_speed": _finite(sweep.capsize_speed)}


def _finite(v: float | None) -> float | None:
    return float(v) if v is not None and np.isfinite(v) else None


def loop_traces(plant: ParameterSet, solved: SolvedReference | None, sil: SilController, speeds: np.ndarray) -> dict[str, Any]:
    """Plant, reference, plant + SIL (matching off) and plant + matching + SIL (matching on)."""
    traces: dict[str, Any] = {"plant": eigen_traces(plant, speeds)}
    if sil.k_low or sil.k_high:
        traces["off"] = eigen_traces(off_loop(plant, sil), speeds)
    if solved is not None:
        traces["reference"] = eigen_traces(reference_loop(solved, NO_SIL), speeds)
        if sil.k_low or sil.k_high:
            traces["reference_sil"] = eigen_traces(reference_loop(solved, sil), speeds)
        traces["on"] = eigen_traces(on_loop(plant, solved, sil), speeds)
    return traces
