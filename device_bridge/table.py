"""The gain table as the bicycle stores it: a speed grid and per-row model-matching gains.

A row is seven float32 values ``(speed, f1, f2, f3, f4, g1, g2)``; the firmware computes

    T_fork = F_total(v_meas) . x + G(v_meas)[1] * T_hand,     x = [phi, delta, phidot, deltadot]

with F and G interpolated linearly in the measured speed ``v_meas`` and clamped at the ends of the
grid. This module is independent of ``refbike.dynamics``; the dynamics core converts into it.
"""

from __future__ import annotations

import hashlib
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from device_bridge.errors import TableError

__all__ = [
    "TABLE_SCHEMA_ID",
    "ROW_FLOATS",
    "ROW_BYTES",
    "MAX_ROWS",
    "GainTable",
    "validate_image",
]

TABLE_SCHEMA_ID = 1
"""Layout id of the table image: rows of 7 little-endian float32 (speed, f1..f4, g1, g2)."""
ROW_FLOATS = 7
ROW_BYTES = 4 * ROW_FLOATS
MAX_ROWS = 256
"""Rows the reference firmware can hold per slot (3 slots of 7 kB each on the Teensy)."""

_ROW_DTYPE = np.dtype("<f4")


def _as_float32(name: str, values: ArrayLike, shape: tuple[int, ...]) -> NDArray[np.float32]:
    array = np.asarray(values, dtype=np.float64)
    if array.shape != shape:
        raise TableError(f"{name} has shape {array.shape}, expected {shape}")
    if not np.all(np.isfinite(array)):
        raise TableError(f"{name} contains non-finite values")
    if np.any(np.abs(array) > np.finfo(np.float32).max):
        raise TableError(f"{name} overflows float32")
    out = array.astype(_ROW_DTYPE).astype(np.float32)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class GainTable:
    """A gain table, rounded to the float32 values the firmware will run.

    Parameters
    ----------
    speeds : array_like, shape (n,)
        Measured-speed grid, m/s, strictly increasing, 1 <= n <= ``MAX_ROWS``.
    F : array_like, shape (n, 4)
        Feedback gains ``F_total`` on x = [phi, delta, phidot, deltadot]: N m/rad for the angles,
        N m s/rad for the rates.
    G : array_like, shape (n, 2)
        Feed-forward gains on [T_phi, T_hand] (dimensionless, N m per N m).

    Notes
    -----
    Equality and hashing use the canonical image, so two tables are equal exactly when the bike
    would run the same numbers.
    """

    speeds: NDArray[np.float32]
    F: NDArray[np.float32]
    G: NDArray[np.float32]

    def __post_init__(self) -> None:
        speeds = np.asarray(self.speeds, dtype=np.float64)
        if speeds.ndim != 1:
            raise TableError(f"speeds must be one-dimensional, got shape {speeds.shape}")
        n = speeds.shape[0]
        if not 1 <= n <= MAX_ROWS:
            raise TableError(f"a table has 1..{MAX_ROWS} rows, got {n}")
        speeds32 = _as_float32("speeds", speeds, (n,))
        if np.any(np.diff(speeds32) <= 0):
            raise TableError("speeds must be strictly increasing (after rounding to float32)")
        object.__setattr__(self, "speeds", speeds32)
        object.__setattr__(self, "F", _as_float32("F", self.F, (n, 4)))
        object.__setattr__(self, "G", _as_float32("G", self.G, (n, 2)))

    @property
    def n_rows(self) -> int:
        """Number of rows."""
        return int(self.speeds.shape[0])

    def rows(self) -> NDArray[np.float32]:
        """The table as an (n, 7) float32 array of rows ``(speed, f1..f4, g1, g2)``."""
        return np.column_stack([self.speeds, self.F, self.G]).astype(np.float32)

    def to_image(self) -> bytes:
        """The bytes staged on the bike: ``n * 28`` bytes, rows of 7 float32 little-endian."""
        return self.rows().astype(_ROW_DTYPE).tobytes()

    @classmethod
    def from_image(cls, image: bytes) -> GainTable:
        """Parse a table image (the inverse of ``to_image``).

        Raises
        ------
        TableError
            If the length is not a whole number of rows or the content is invalid.
        """
        if len(image) == 0 or len(image) % ROW_BYTES:
            raise TableError(f"image of {len(image)} bytes is not a whole number of rows")
        rows = np.frombuffer(image, dtype=_ROW_DTYPE).reshape(-1, ROW_FLOATS)
        return cls(speeds=rows[:, 0], F=rows[:, 1:5], G=rows[:, 5:7])

    def canonical_bytes(self) -> bytes:
        """Schema id and row count (u16 LE each) followed by the image; input of ``content_hash``."""
        return struct.pack("<HH", TABLE_SCHEMA_ID, self.n_rows) + self.to_image()

    @property
    def content_hash(self) -> str:
        """SHA-256 hex digest of ``canonical_bytes()``; the id logged for every push."""
        return hashlib.sha256(self.canonical_bytes()).hexdigest()

    def gains_at(self, measured_speed: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """F (4,) and G (2,) at ``measured_speed`` (m/s), linear in speed, clamped at the ends."""
        speeds = self.speeds.astype(np.float64)
        v = float(np.clip(measured_speed, speeds[0], speeds[-1]))
        F = np.array([np.interp(v, speeds, self.F[:, k].astype(np.float64)) for k in range(4)])
        G = np.array([np.interp(v, speeds, self.G[:, k].astype(np.float64)) for k in range(2)])
        return F, G

    def fork_torque(self, measured_speed: float, state: ArrayLike, hand_torque: float) -> float:
        """Commanded fork torque, N m: ``F(v) . x + G(v)[1] * T_hand`` (x in rad and rad/s)."""
        F, G = self.gains_at(measured_speed)
        return float(F @ np.asarray(state, dtype=np.float64) + G[1] * hand_torque)

    def __eq__(self, other: Any) -> bool:
        if not isinstance(other, GainTable):
            return NotImplemented
        return self.to_image() == other.to_image()

    def __hash__(self) -> int:
        return hash(self.to_image())

    def __repr__(self) -> str:
        return (
            f"GainTable(n_rows={self.n_rows}, speeds={float(self.speeds[0]):g}.."
            f"{float(self.speeds[-1]):g} m/s, hash={self.content_hash[:12]})"
        )


def validate_image(image: bytes) -> str | None:
    """Check a staged image the way the firmware does; return the reason it is invalid, or None."""
    try:
        GainTable.from_image(image)
    except TableError as exc:
        return str(exc)
    return None
