"""Analysis windows: a row range of a recording, how it was chosen and how good it is."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

__all__ = ["Window", "override_window", "WINDOW_SOURCES"]

#: ``auto``: found by segmentation; ``manifest``: from an analysis-windows file; ``manual``: a person
#: adjusted or drew it (kept in preference to any automatic result).
WINDOW_SOURCES = ("auto", "manifest", "manual")


@dataclass(frozen=True)
class Window:
    """Rows ``start`` (inclusive) to ``stop`` (exclusive), 0-based data rows.

    Attributes
    ----------
    start, stop : int
        Row range.
    kind : {"impulse", "sine"}
        What the window holds.
    quality : float or None
        0 (useless) to 1 (clean); ``None`` when not assessed (hand-picked windows).
    source : {"auto", "manifest", "manual"}
    original : Window or None
        For a manual override: the window it replaced (so the adjustment can be reviewed).
    note : str
        Why the detector scored it as it did.
    """

    start: int
    stop: int
    kind: str
    quality: float | None = None
    source: str = "auto"
    original: Window | None = None
    note: str = ""

    def __post_init__(self) -> None:
        if not (isinstance(self.start, int) and isinstance(self.stop, int)) or self.start < 0 or self.stop <= self.start:
            raise ValueError(f"window: need 0 <= start < stop, got {self.start!r}..{self.stop!r}")
        if self.kind not in ("impulse", "sine"):
            raise ValueError(f"window.kind: must be 'impulse' or 'sine', got {self.kind!r}")
        if self.source not in WINDOW_SOURCES:
            raise ValueError(f"window.source: must be one of {WINDOW_SOURCES}, got {self.source!r}")

    @property
    def length(self) -> int:
        """Number of rows."""
        return self.stop - self.start

    def as_dict(self) -> dict[str, Any]:
        """JSON-able dict (``[start, stop]`` plus provenance)."""
        out: dict[str, Any] = {"start": self.start, "stop": self.stop, "kind": self.kind, "source": self.source,
                               "quality": self.quality}
        if self.note:
            out["note"] = self.note
        if self.original is not None:
            out["original"] = {"start": self.original.start, "stop": self.original.stop, "source": self.original.source}
        return out


def override_window(window: Window, start: int, stop: int) -> Window:
    """A person's adjustment of ``window``: same kind, ``source="manual"``, the original kept."""
    return replace(window, start=int(start), stop=int(stop), source="manual", quality=None,
                   original=window if window.source != "manual" else window.original, note="adjusted by hand")
