"""The gain table as the bicycle stores it: a speed grid, per-row gains, and a compensation block.

A row is seven float32 values ``(speed, f1, f2, f3, f4, g1, g2)``. A plain table (schema 1) is
rows only; a compensated table (schema 2, PROTOCOL.md section 5) appends the compensation block
of contract section 5 as eight float32 values (:data:`COMPENSATION_FIELDS`). The firmware
computes, with ``x_m = [phi, delta, phidot, deltadot]`` measured (``deltadot`` the backward
difference of the measured fork angle):

    x_c = [phi, delta / s_fork, phidot / s_gyro, deltadot / s_fork],  v_c = (v_m - offset) / slope
    T_fork = (F(v_c) . x_c + G(v_c)[1] T_hand + c x_c[3] + tau tanh(x_c[3] / width)) / k

clipped to the motor's limit, F and G linear in ``v_c`` and clamped at the ends of the grid (a
plain table is the identity block). This module is independent of ``refbike.dynamics``; the
dynamics core converts into it.
"""

from __future__ import annotations

import hashlib
import math
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from device_bridge.errors import TableError

__all__ = [
    "TABLE_SCHEMA_ID",
    "COMPENSATED_SCHEMA_ID",
    "SUPPORTED_SCHEMA_IDS",
    "COMPENSATION_FIELDS",
    "COMPENSATION_BYTES",
    "COMPENSATION_BOUNDS",
    "image_schema",
    "ROW_FLOATS",
    "ROW_BYTES",
    "MAX_ROWS",
    "DeviceImage",
    "validate_image",
]

TABLE_SCHEMA_ID = 1
"""Layout id of the table image: rows of 7 little-endian float32 (speed, f1..f4, g1, g2)."""
COMPENSATED_SCHEMA_ID = 2
"""Layout id of a compensated image: the rows of schema 1, then the compensation block."""
SUPPORTED_SCHEMA_IDS = (TABLE_SCHEMA_ID, COMPENSATED_SCHEMA_ID)
COMPENSATION_FIELDS = ("fork_encoder_scale", "lean_rate_gyro_scale", "speed_slope", "speed_offset",
                       "motor_torque_gain", "steer_viscous_friction", "coulomb_tau", "coulomb_width")
"""The block's float32 values, in image order (units of contract section 5: m/s, N m s/rad, N m, rad/s)."""
COMPENSATION_IDENTITY = (1.0, 1.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.05)
COMPENSATION_BOUNDS = ((0.2, 5.0), (0.2, 5.0), (0.5, 2.0), (-2.0, 2.0), (0.1, 3.0), (-2.0, 5.0), (0.0, 2.0), (1e-3, 10.0))
"""What a firmware accepts per field (a value outside is a diagnosis gone wrong)."""
COMPENSATION_BYTES = 4 * len(COMPENSATION_FIELDS)
ROW_FLOATS = 7
ROW_BYTES = 4 * ROW_FLOATS
MAX_ROWS = 256
"""Rows the reference firmware can hold per slot (3 slots of 7 kB each on the Teensy)."""

_ROW_DTYPE = np.dtype("<f4")


def image_schema(n_rows: int, total_bytes: int) -> int | None:
    """Schema of an image of ``total_bytes`` holding ``n_rows`` rows, or None for neither layout."""
    if total_bytes == n_rows * ROW_BYTES:
        return TABLE_SCHEMA_ID
    if total_bytes == n_rows * ROW_BYTES + COMPENSATION_BYTES:
        return COMPENSATED_SCHEMA_ID
    return None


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
class DeviceImage:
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
    compensation : array_like, shape (8,), optional
        The compensation block in :data:`COMPENSATION_FIELDS` order; None: a plain table.

    Notes
    -----
    Equality and hashing use the canonical image, so two tables are equal exactly when the bike
    would run the same numbers.
    """

    speeds: NDArray[np.float32]
    F: NDArray[np.float32]
    G: NDArray[np.float32]
    compensation: NDArray[np.float32] | None = None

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
        if self.compensation is not None:
            block = _as_float32("compensation", self.compensation, (len(COMPENSATION_FIELDS),))
            for name, value, (lo, hi) in zip(COMPENSATION_FIELDS, block, COMPENSATION_BOUNDS):
                if not lo <= float(value) <= hi:
                    raise TableError(f"compensation.{name} = {float(value):g} is outside [{lo:g}, {hi:g}]")
            object.__setattr__(self, "compensation", block)

    @classmethod
    def with_compensation(cls, speeds: ArrayLike, F: ArrayLike, G: ArrayLike, **block: float) -> DeviceImage:
        """A compensated table from named entries (:data:`COMPENSATION_FIELDS`; absent = identity)."""
        unknown = set(block) - set(COMPENSATION_FIELDS)
        if unknown:
            raise TableError(f"compensation: unknown entries {sorted(unknown)}")
        values = [float(block.get(k, d)) for k, d in zip(COMPENSATION_FIELDS, COMPENSATION_IDENTITY)]
        return cls(speeds, F, G, np.array(values))

    @classmethod
    def from_contract(cls, doc: Any) -> DeviceImage:
        """From the gain-table JSON of contract section 5 (``speeds``, ``F_total``, ``G``, optional
        ``compensation``; other keys such as ``source`` or ``predicted`` are ignored).

        Raises
        ------
        TableError
            Naming the entry at fault.
        """
        if not isinstance(doc, dict) or not all(k in doc for k in ("speeds", "F_total", "G")):
            raise TableError("table: needs speeds, F_total and G")
        block = doc.get("compensation") or {}
        if not isinstance(block, dict):
            raise TableError("compensation: must be an object")
        flat: dict[str, Any] = {}
        for key, value in block.items():
            if key == "speed_sensor" and isinstance(value, dict) and set(value) <= {"slope", "offset"}:
                flat.update({f"speed_{k}": v for k, v in value.items()})
            elif key == "steer_coulomb_friction" and isinstance(value, dict) and set(value) == {"tau", "width"}:
                flat.update({f"coulomb_{k}": v for k, v in value.items()})
            elif key in ("fork_encoder_scale", "lean_rate_gyro_scale", "motor_torque_gain", "steer_viscous_friction"):
                flat[key] = value
            else:
                raise TableError(f"compensation.{key}: unknown entry or wrong shape")
        for key, value in flat.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TableError(f"compensation.{key}: must be a number, got {value!r}")
        try:
            if not flat:
                return cls(doc["speeds"], doc["F_total"], doc["G"])
            return cls.with_compensation(doc["speeds"], doc["F_total"], doc["G"], **flat)
        except (TypeError, ValueError) as exc:
            raise TableError(f"table: {exc}") from None

    @property
    def schema_id(self) -> int:
        """The image layout: 1 plain, 2 with the compensation block."""
        return TABLE_SCHEMA_ID if self.compensation is None else COMPENSATED_SCHEMA_ID

    @property
    def n_rows(self) -> int:
        """Number of rows."""
        return int(self.speeds.shape[0])

    def rows(self) -> NDArray[np.float32]:
        """The table as an (n, 7) float32 array of rows ``(speed, f1..f4, g1, g2)``."""
        return np.column_stack([self.speeds, self.F, self.G]).astype(np.float32)

    def to_image(self) -> bytes:
        """The bytes staged on the bike: ``n * 28`` bytes, rows of 7 float32 little-endian, then
        (schema 2) the 32-byte compensation block."""
        image = self.rows().astype(_ROW_DTYPE).tobytes()
        if self.compensation is not None:
            image += self.compensation.astype(_ROW_DTYPE).tobytes()
        return image

    @classmethod
    def from_image(cls, image: bytes) -> DeviceImage:
        """Parse a table image (the inverse of ``to_image``).

        Raises
        ------
        TableError
            If the length is not a whole number of rows or the content is invalid.
        """
        block = None
        if len(image) % ROW_BYTES == COMPENSATION_BYTES % ROW_BYTES and len(image) > COMPENSATION_BYTES:
            block = np.frombuffer(image[-COMPENSATION_BYTES:], dtype=_ROW_DTYPE)
            image = image[:-COMPENSATION_BYTES]
        if len(image) == 0 or len(image) % ROW_BYTES:
            raise TableError(f"image of {len(image)} bytes is not a whole number of rows")
        rows = np.frombuffer(image, dtype=_ROW_DTYPE).reshape(-1, ROW_FLOATS)
        return cls(speeds=rows[:, 0], F=rows[:, 1:5], G=rows[:, 5:7], compensation=block)

    def canonical_bytes(self) -> bytes:
        """Schema id and row count (u16 LE each) followed by the image; input of ``content_hash``."""
        return struct.pack("<HH", self.schema_id, self.n_rows) + self.to_image()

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

    def fork_torque(self, measured_speed: float, state: ArrayLike, hand_torque: float, motor_limit: float = math.inf) -> float:
        """Commanded fork torque, N m, by the law of the module docstring (float64 arithmetic on
        the float32 table; ``state`` as measured, rad and rad/s; clipped to +/- ``motor_limit``)."""
        x = np.asarray(state, dtype=np.float64)
        if self.compensation is None:
            F, G = self.gains_at(measured_speed)
            torque = float(F @ x) + float(G[1]) * hand_torque
        else:
            s_fork, s_gyro, slope, offset, k, c, tau, width = (float(v) for v in self.compensation)
            x = x * np.array([1.0, 1 / s_fork, 1 / s_gyro, 1 / s_fork])
            F, G = self.gains_at((measured_speed - offset) / slope)
            torque = float(F @ x) + float(G[1]) * hand_torque + c * float(x[3])
            if tau:
                torque += tau * math.tanh(float(x[3]) / width)
            torque /= k
        return float(min(max(torque, -motor_limit), motor_limit))

    def __eq__(self, other: Any) -> bool:
        if not isinstance(other, DeviceImage):
            return NotImplemented
        return self.to_image() == other.to_image()

    def __hash__(self) -> int:
        return hash(self.to_image())

    def __repr__(self) -> str:
        return (
            f"DeviceImage(n_rows={self.n_rows}, speeds={float(self.speeds[0]):g}.."
            f"{float(self.speeds[-1]):g} m/s, schema={self.schema_id}, hash={self.content_hash[:12]})"
        )


def validate_image(image: bytes) -> str | None:
    """Check a staged image the way the firmware does; return the reason it is invalid, or None."""
    try:
        DeviceImage.from_image(image)
    except TableError as exc:
        return str(exc)
    return None
