"""The in-memory recording: named columns as read-only numpy arrays plus trial metadata."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "TEENSY_COLUMNS",
    "TEENSY_COLUMNS_11",
    "COLUMN_UNITS",
    "PLAUSIBLE_RANGE",
    "TrialMetadata",
    "Recording",
    "RecordingSummary",
]

#: The 13 columns of the current Teensy log, in file order (SI units, radians).
TEENSY_COLUMNS: tuple[str, ...] = (
    "sil_command", "speed", "lean_angle", "lean_rate", "hand_angle", "fork_angle", "fork_rate",
    "lean_torque", "hand_torque", "x_acceleration", "y_acceleration", "command_fork", "command_hand",
)
#: The older 11-column layout (before the IMU accelerations were logged).
TEENSY_COLUMNS_11: tuple[str, ...] = tuple(c for c in TEENSY_COLUMNS if c not in ("x_acceleration", "y_acceleration"))

COLUMN_UNITS: Mapping[str, str] = MappingProxyType({
    "time_s": "s", "sil_command": "N m", "speed": "m/s", "lean_angle": "rad", "lean_rate": "rad/s",
    "hand_angle": "rad", "fork_angle": "rad", "fork_rate": "rad/s", "lean_torque": "N m",
    "hand_torque": "N m", "x_acceleration": "m/s^2", "y_acceleration": "m/s^2", "command_fork": "N m",
    "command_hand": "N m",
})

#: Physically possible values per column; anything outside is a corrupt cell, not a measurement.
#: Deliberately generous (a fallen bicycle still passes) so that only impossible values are refused.
PLAUSIBLE_RANGE: Mapping[str, tuple[float, float]] = MappingProxyType({
    "time_s": (0.0, 1.0e6),
    "sil_command": (-100.0, 100.0),
    "speed": (-5.0, 30.0),
    "lean_angle": (-math.pi, math.pi),
    "lean_rate": (-50.0, 50.0),
    "hand_angle": (-4 * math.pi, 4 * math.pi),
    "fork_angle": (-4 * math.pi, 4 * math.pi),
    "fork_rate": (-500.0, 500.0),
    "lean_torque": (-500.0, 500.0),
    "hand_torque": (-100.0, 100.0),
    "x_acceleration": (-200.0, 200.0),
    "y_acceleration": (-200.0, 200.0),
    "command_fork": (-100.0, 100.0),
    "command_hand": (-100.0, 100.0),
})

KINDS = ("impulse", "sine")
CONTROLLERS = ("sil", "mm")


@dataclass(frozen=True)
class TrialMetadata:
    """What a recording is: trial kind, controller state and conditions.

    Attributes
    ----------
    kind : {"impulse", "sine"} or None
        Trial kind.
    controller : {"sil", "mm"} or None
        ``"sil"``: model matching off (SIL only); ``"mm"``: model matching + SIL.
    speed_mps : float or None
        Treadmill (true) speed, m/s.
    frequency_hz : float or None
        Nominal input frequency of a sine trial, Hz.
    source : str
        Where the metadata came from: ``"manifest"``, ``"filename"``, ``"form"``, ``"file"`` or ``""``.
    """

    kind: str | None = None
    controller: str | None = None
    speed_mps: float | None = None
    frequency_hz: float | None = None
    source: str = ""

    def __post_init__(self) -> None:
        if self.kind is not None and self.kind not in KINDS:
            raise ValueError(f"kind: must be one of {KINDS}, got {self.kind!r}")
        if self.controller is not None and self.controller not in CONTROLLERS:
            raise ValueError(f"controller: must be one of {CONTROLLERS}, got {self.controller!r}")
        for name in ("speed_mps", "frequency_hz"):
            value = getattr(self, name)
            if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be a positive number, got {value!r}")

    def merged(self, other: TrialMetadata | None) -> TrialMetadata:
        """Return a copy whose unset fields are filled from ``other``."""
        if other is None:
            return self
        return TrialMetadata(
            kind=self.kind if self.kind is not None else other.kind,
            controller=self.controller if self.controller is not None else other.controller,
            speed_mps=self.speed_mps if self.speed_mps is not None else other.speed_mps,
            frequency_hz=self.frequency_hz if self.frequency_hz is not None else other.frequency_hz,
            source=self.source or other.source,
        )

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-able)."""
        return {"kind": self.kind, "controller": self.controller, "speed_mps": self.speed_mps,
                "frequency_hz": self.frequency_hz, "source": self.source}


def _frozen(array: NDArray[np.float64]) -> NDArray[np.float64]:
    out = np.ascontiguousarray(array, dtype=np.float64)
    if out is array:
        out = out.copy()
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class Recording:
    """A recorded (or simulated) trial.

    Attributes
    ----------
    columns : Mapping[str, ndarray]
        Column name -> read-only float64 array, all the same length (SI units, see
        :data:`COLUMN_UNITS`).
    sample_rate_hz : float
        Nominal sample rate, Hz (the Teensy loop runs at 100 Hz).
    metadata : TrialMetadata
        Kind, controller, speed, frequency.
    time_s : ndarray or None
        Sample times, s, when the file had a time column; otherwise ``None`` and
        :meth:`time` returns ``arange(n) / sample_rate_hz``.
    name : str
        File name or label.
    """

    columns: Mapping[str, NDArray[np.float64]]
    sample_rate_hz: float
    metadata: TrialMetadata = field(default_factory=TrialMetadata)
    time_s: NDArray[np.float64] | None = None
    name: str = ""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sample_rate_hz) and self.sample_rate_hz > 0):
            raise ValueError(f"sample_rate_hz: must be positive, got {self.sample_rate_hz!r}")
        cols = {k: _frozen(v) for k, v in self.columns.items()}
        lengths = {k: v.shape for k, v in cols.items()}
        if len({s for s in lengths.values()}) > 1 or any(len(s) != 1 for s in lengths.values()):
            raise ValueError(f"columns: must be 1-D arrays of one length, got shapes {lengths}")
        object.__setattr__(self, "columns", MappingProxyType(cols))
        if self.time_s is not None:
            t = _frozen(self.time_s)
            if t.shape != (self.n_rows,):
                raise ValueError(f"time_s: length {t.shape} does not match the columns ({self.n_rows})")
            object.__setattr__(self, "time_s", t)

    @classmethod
    def from_arrays(cls, sample_rate_hz: float, metadata: TrialMetadata | None = None, name: str = "",
                    **columns: Any) -> Recording:
        """Build a recording from plain arrays, e.g. a simulated response.

        Examples
        --------
        >>> rec = Recording.from_arrays(100.0, lean_rate=np.zeros(10), hand_torque=np.zeros(10))
        >>> rec.n_rows
        10
        """
        return cls(columns={k: np.asarray(v, dtype=float) for k, v in columns.items()},
                   sample_rate_hz=float(sample_rate_hz), metadata=metadata or TrialMetadata(), name=name)

    @property
    def n_rows(self) -> int:
        """Number of samples."""
        for value in self.columns.values():
            return int(value.shape[0])
        return 0

    @property
    def names(self) -> tuple[str, ...]:
        """Column names in file order."""
        return tuple(self.columns)

    def __getitem__(self, name: str) -> NDArray[np.float64]:
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f"{self.name or 'recording'}: has no column {name!r} (columns: {', '.join(self.columns)})") from None

    def __contains__(self, name: object) -> bool:
        return name in self.columns

    def time(self) -> NDArray[np.float64]:
        """Sample times, s (the time column if the file had one)."""
        if self.time_s is not None:
            return self.time_s
        return np.arange(self.n_rows, dtype=float) / self.sample_rate_hz

    def with_metadata(self, metadata: TrialMetadata) -> Recording:
        """Copy with other metadata (arrays are shared, they are read-only)."""
        return replace(self, metadata=metadata)


@dataclass(frozen=True)
class RecordingSummary:
    """What a checked recording holds, without its samples (from a bounded-memory scan).

    Attributes
    ----------
    names : tuple of str
        Column names in file order (as :attr:`Recording.names`: without ``time_s``).
    n_rows : int
        Number of samples.
    sample_rate_hz : float
        Nominal sample rate, Hz.
    metadata : TrialMetadata
    name : str
        File name or label.
    """

    names: tuple[str, ...]
    n_rows: int
    sample_rate_hz: float
    metadata: TrialMetadata = field(default_factory=TrialMetadata)
    name: str = ""

    def with_metadata(self, metadata: TrialMetadata) -> RecordingSummary:
        """Copy with other metadata."""
        return replace(self, metadata=metadata)
