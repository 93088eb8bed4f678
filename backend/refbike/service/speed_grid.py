"""The one speed-grid grammar of the CLI and the API: ``START:STOP:N`` or ``S1,S2,...``.

Either form gives 1 to :data:`MAX_SPEEDS` finite, strictly increasing values within
+/-:data:`MAX_ABS_SPEED` (m/s, or Hz for frequency grids); ``positive`` refuses zero and below.
``START:STOP:N`` is ``N`` values from ``START`` to ``STOP`` inclusive (``numpy.linspace``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from refbike.service.errors import Invalid

__all__ = ["MAX_SPEEDS", "MAX_ABS_SPEED", "SPEEDS_HELP", "SpeedGridError", "parse_grid"]

#: how the grammar is described to a caller
SPEEDS_HELP = "START:STOP:N (m/s) or a comma-separated list"
#: values one grid may hold (the work of a sweep grows with it)
MAX_SPEEDS = 2000
#: largest magnitude of a value, m/s
MAX_ABS_SPEED = 100.0


class SpeedGridError(Invalid, ValueError):
    """A grid that does not follow the grammar; the message says what is wrong."""

    default_title = "Invalid speeds"


def _grid(text: str, form: str) -> NDArray[np.float64]:
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise ValueError(f"expected START:STOP:N such as 0:10:101, got {text!r}")
        try:
            start, stop, n = float(parts[0]), float(parts[1]), int(parts[2])
        except ValueError:
            raise ValueError(f"expected START:STOP:N such as 0:10:101, got {text!r}") from None
        if not 1 <= n <= MAX_SPEEDS:
            raise ValueError(f"N must be in 1..{MAX_SPEEDS}, got {n}")
        if not (math.isfinite(start) and math.isfinite(stop)):
            raise ValueError(f"START and STOP must be finite, got {text!r}")
        if n > 1 and not stop > start:
            raise ValueError(f"STOP must exceed START when N > 1, got {text!r}")
        return np.linspace(start, stop, n)
    if form == "range":
        raise ValueError(f"expected START:STOP:N such as 0:10:101, got {text!r}")
    try:
        values = np.array([float(s) for s in text.split(",") if s.strip()])
    except ValueError:
        raise ValueError(f"expected START:STOP:N or a comma-separated list, got {text!r}") from None
    if not 1 <= values.size <= MAX_SPEEDS:
        raise ValueError(f"give 1..{MAX_SPEEDS} values, got {values.size}")
    return values


def parse_grid(text: str, *, form: str = "any", positive: bool = False, field: str = "speeds") -> NDArray[np.float64]:
    """Parse a grid (see the module docstring).

    Parameters
    ----------
    text : str
    form : {"any", "range", "list"}
        Which forms are accepted.
    positive : bool
        Refuse values <= 0.
    field : str
        The request field or option named in the error.

    Raises
    ------
    SpeedGridError
        Naming ``field`` and saying what is wrong.
    """
    try:
        if form == "list" and ":" in text:
            raise ValueError(f"expected a comma-separated list, got {text!r}")
        values = _grid(text, form)
        if not np.all(np.isfinite(values)) or np.any(np.abs(values) > MAX_ABS_SPEED):
            raise ValueError(f"values must be finite and within +/-{MAX_ABS_SPEED:g}")
        if positive and np.any(values <= 0):
            raise ValueError(f"values must be positive, got {text!r}")
        if values.size > 1 and np.any(np.diff(values) <= 0):
            raise ValueError("values must be strictly increasing")
    except ValueError as exc:
        raise SpeedGridError(str(exc), field) from None
    return values
