"""The one JSON encoder of the service: stored results, plot documents and cached response bodies.

:func:`plain` turns what the numerics return (dataclasses, enums, numpy values, complex numbers,
paths, datetimes) into plain JSON values, NaN and infinities as ``null``; :func:`render_json` gives
the bytes FastAPI's default response would.
"""

from __future__ import annotations

import dataclasses
import json
import math
from datetime import date, datetime
from enum import Enum
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["plain", "shown", "render_json", "finite_or_none", "MAX_DEPTH"]

#: deeper than any document RefBike makes; a deeper value is refused rather than stored
MAX_DEPTH = 64


def finite_or_none(x: float | None) -> float | None:
    """``x`` as a float, or ``None`` when missing or not finite."""
    return None if x is None or not math.isfinite(x) else float(x)


def plain(value: Any, _depth: int = 0) -> Any:
    """JSON-ready copy of ``value``.

    Raises
    ------
    ValueError
        For a value nested deeper than :data:`MAX_DEPTH` (it could not be stored and listed safely).
    """
    if _depth > MAX_DEPTH:
        raise ValueError(f"value nested deeper than {MAX_DEPTH} levels")
    d = _depth + 1
    if isinstance(value, bool) or value is None or isinstance(value, (str, int)):
        return value
    if isinstance(value, float):
        return finite_or_none(value)
    if isinstance(value, Enum):
        return plain(value.value, d)
    if isinstance(value, dict):
        return {str(k): plain(v, d) for k, v in value.items()}
    if isinstance(value, (list, tuple, set)):
        return [plain(v, d) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist(), d)
    if isinstance(value, np.generic):
        return plain(value.item(), d)
    if isinstance(value, complex):
        return [finite_or_none(value.real), finite_or_none(value.imag)]
    if isinstance(value, (datetime, date)):
        return value.isoformat()
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "to_dict"):
        return plain(value.to_dict(), d)
    if hasattr(value, "as_dict"):
        return plain(value.as_dict(), d)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return plain(dataclasses.asdict(value), d)
    return str(value)


def shown(value: Any) -> Any:
    """A stored JSON value as a listing can always show it: ``plain(value)``, or for a value nested too
    deeply (stored before its schema bounded it) a note saying so, so one row never breaks a listing."""
    try:
        return plain(value)
    except ValueError as exc:
        return {"unreadable": str(exc)}


def render_json(doc: Any) -> bytes:
    """Bytes exactly as FastAPI's default JSONResponse renders ``doc``."""
    return json.dumps(doc, ensure_ascii=False, allow_nan=False, indent=None, separators=(",", ":")).encode("utf-8")
