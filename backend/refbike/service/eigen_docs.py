"""The contract's ``refbike eig`` document of a bicycle or of a stored design's reference."""

from __future__ import annotations

from typing import Any

import numpy as np

from refbike.dynamics.modes import eigen_sweep
from refbike.service.encoding import finite_or_none

__all__ = ["eigen_doc"]


def eigen_doc(system: Any, speeds: np.ndarray) -> dict[str, Any]:
    """Eigenvalues per speed as ``[re, im]`` pairs (1/s), the labelled modes and the critical speeds (m/s)."""
    sweep = eigen_sweep(system, speeds)
    eigs = [[[float(z.real), float(z.imag)] for z in row] for row in sweep.eigenvalues]
    return {"speeds": [float(v) for v in sweep.speeds], "eigenvalues": eigs,
            "modes": {name: sweep.mode_pairs(name) for name in ("weave", "capsize", "castor")},
            "weave_speed": finite_or_none(sweep.weave_speed), "capsize_speed": finite_or_none(sweep.capsize_speed)}
