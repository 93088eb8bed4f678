"""The compensation block of a gain table and the firmware law that runs it (contract section 5).

A compensated table is a plain model-matching table (``speeds``, ``F_total``, ``G``) plus the
inverses of the sensor and actuator errors a diagnosis found and the friction it found. Every
10 ms the firmware computes, from the measured lean angle ``phi_m``, fork angle ``delta_m`` (its
rate ``deltadot_m`` the backward difference of ``delta_m``), lean rate ``phidot_m``, speed ``v_m``
and hand torque ``T_hand``:

    delta_c = delta_m / s_fork,  deltadot_c = deltadot_m / s_fork,  phidot_c = phidot_m / s_gyro,
    v_c = (v_m - offset) / slope,  x_c = [phi_m, delta_c, phidot_c, deltadot_c],
    T = (F_total(v_c) x_c + G(v_c) [0, T_hand] + c deltadot_c + tau tanh(deltadot_c / width)) / k

clipped to the motor's limit, with ``F_total`` and ``G`` linear in ``v_c`` and held at the ends.
:func:`firmware_command` is that law; the C++ reference (``device_bridge/firmware``) must agree
with it to 1e-9.

Linearised at rest the law is the table controller of :class:`CompensatedController`: the sensor
inverses scale the columns, ``c + tau / width`` adds to the fork-rate gain (the tanh term's slope
at zero, the anti-damping the safety gate must see), everything divided by ``k``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from refbike.dynamics.controllers import Controller

__all__ = ["Compensation", "CompensationError", "CompensatedController", "IDENTITY", "firmware_command",
           "interpolate_gains", "COMPENSATION_BOUNDS"]

#: accepted range of each entry (a value outside is a diagnosis gone wrong, not a bike)
COMPENSATION_BOUNDS: Mapping[str, tuple[float, float]] = {
    "fork_encoder_scale": (0.2, 5.0),
    "lean_rate_gyro_scale": (0.2, 5.0),
    "speed_slope": (0.5, 2.0),
    "speed_offset": (-2.0, 2.0),
    "motor_torque_gain": (0.1, 3.0),
    "steer_viscous_friction": (-2.0, 5.0),
    "coulomb_tau": (0.0, 2.0),
    "coulomb_width": (1e-3, 10.0),
}


class CompensationError(ValueError):
    """A compensation block that is malformed or out of range (the message names the entry)."""


@dataclass(frozen=True)
class Compensation:
    """The contract's ``compensation`` block; the defaults are the identity.

    Attributes
    ----------
    fork_encoder_scale, lean_rate_gyro_scale : float
        Measured / true, as diagnosed (the law divides by them).
    speed_slope, speed_offset : float
        ``v_m = slope v + offset`` (offset m/s), as diagnosed.
    motor_torque_gain : float
        Applied / commanded fork torque, as diagnosed.
    steer_viscous_friction : float
        Viscous friction the law adds back, N m s/rad.
    coulomb_tau, coulomb_width : float
        Coulomb compensation ``tau tanh(deltadot_c / width)``: N m and rad/s.
    """

    fork_encoder_scale: float = 1.0
    lean_rate_gyro_scale: float = 1.0
    speed_slope: float = 1.0
    speed_offset: float = 0.0
    motor_torque_gain: float = 1.0
    steer_viscous_friction: float = 0.0
    coulomb_tau: float = 0.0
    coulomb_width: float = 0.05

    def __post_init__(self) -> None:
        for key, (lo, hi) in COMPENSATION_BOUNDS.items():
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and lo <= value <= hi):
                raise CompensationError(f"compensation.{_contract_name(key)}: must be a number within [{lo:g}, {hi:g}], got {value!r}")

    @property
    def is_identity(self) -> bool:
        return self == IDENTITY

    def corrected_speed(self, v_m: ArrayLike) -> NDArray[np.float64]:
        """``v_c = (v_m - offset) / slope``, m/s."""
        return (np.asarray(v_m, dtype=float) - self.speed_offset) / self.speed_slope

    @property
    def state_inverse(self) -> NDArray[np.float64]:
        """What the law multiplies the measured state by: ``[1, 1/s_fork, 1/s_gyro, 1/s_fork]``."""
        return np.array([1.0, 1 / self.fork_encoder_scale, 1 / self.lean_rate_gyro_scale, 1 / self.fork_encoder_scale])

    def to_dict(self) -> dict[str, Any]:
        """The contract's form; entries at their identity value are left out (absent = identity)."""
        out: dict[str, Any] = {}
        if self.fork_encoder_scale != 1.0:
            out["fork_encoder_scale"] = self.fork_encoder_scale
        if self.lean_rate_gyro_scale != 1.0:
            out["lean_rate_gyro_scale"] = self.lean_rate_gyro_scale
        if (self.speed_slope, self.speed_offset) != (1.0, 0.0):
            out["speed_sensor"] = {"slope": self.speed_slope, "offset": self.speed_offset}
        if self.motor_torque_gain != 1.0:
            out["motor_torque_gain"] = self.motor_torque_gain
        if self.steer_viscous_friction != 0.0:
            out["steer_viscous_friction"] = self.steer_viscous_friction
        if self.coulomb_tau != 0.0:
            out["steer_coulomb_friction"] = {"tau": self.coulomb_tau, "width": self.coulomb_width}
        return out

    @classmethod
    def from_dict(cls, block: Mapping[str, Any] | None) -> Compensation:
        """Parse the contract's block (None or empty: the identity).

        Raises
        ------
        CompensationError
            For an unknown key, a wrong shape or a value out of :data:`COMPENSATION_BOUNDS`.
        """
        if not block:
            return IDENTITY
        if not isinstance(block, Mapping):
            raise CompensationError("compensation: must be an object")
        known = {"fork_encoder_scale", "lean_rate_gyro_scale", "speed_sensor", "motor_torque_gain",
                 "steer_viscous_friction", "steer_coulomb_friction"}
        unknown = set(block) - known
        if unknown:
            raise CompensationError(f"compensation: unknown entries {sorted(unknown)} (known: {', '.join(sorted(known))})")
        kw: dict[str, float] = {}
        for key in ("fork_encoder_scale", "lean_rate_gyro_scale", "motor_torque_gain", "steer_viscous_friction"):
            if key in block:
                kw[key] = _number(block[key], key)
        if "speed_sensor" in block:
            sub = _object(block["speed_sensor"], "speed_sensor", {"slope", "offset"})
            kw["speed_slope"] = _number(sub.get("slope", 1.0), "speed_sensor.slope")
            kw["speed_offset"] = _number(sub.get("offset", 0.0), "speed_sensor.offset")
        if "steer_coulomb_friction" in block:
            sub = _object(block["steer_coulomb_friction"], "steer_coulomb_friction", {"tau", "width"})
            if "tau" not in sub or "width" not in sub:
                raise CompensationError("compensation.steer_coulomb_friction: needs both tau (N m) and width (rad/s)")
            kw["coulomb_tau"] = _number(sub["tau"], "steer_coulomb_friction.tau")
            kw["coulomb_width"] = _number(sub["width"], "steer_coulomb_friction.width")
        return cls(**kw)


def _contract_name(key: str) -> str:
    return {"speed_slope": "speed_sensor.slope", "speed_offset": "speed_sensor.offset",
            "coulomb_tau": "steer_coulomb_friction.tau", "coulomb_width": "steer_coulomb_friction.width"}.get(key, key)


def _number(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise CompensationError(f"compensation.{key}: must be a finite number, got {value!r}")
    return float(value)


def _object(value: Any, key: str, keys: set[str]) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise CompensationError(f"compensation.{key}: must be an object with {', '.join(sorted(keys))}")
    unknown = set(value) - keys
    if unknown:
        raise CompensationError(f"compensation.{key}: unknown entries {sorted(unknown)}")
    return value


IDENTITY = Compensation()


def interpolate_gains(speeds: ArrayLike, F_total: ArrayLike, G: ArrayLike, v: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``F_total (4,)`` and ``G (2,)`` linear in ``v`` between rows, held at the ends."""
    s = np.asarray(speeds, dtype=float)
    F = np.asarray(F_total, dtype=float)
    Gm = np.asarray(G, dtype=float)
    return (np.array([np.interp(v, s, F[:, j]) for j in range(4)]),
            np.array([np.interp(v, s, Gm[:, j]) for j in range(2)]))


def firmware_command(speeds: ArrayLike, F_total: ArrayLike, G: ArrayLike, compensation: Compensation,
                     measured: ArrayLike, v_m: float, hand_torque: float, motor_limit: float = math.inf) -> float:
    """The fork torque command of one sample, N m (the contract's firmware law).

    Parameters
    ----------
    speeds, F_total, G : array_like, shapes (n,), (n, 4), (n, 2)
        The table (m/s; N m/rad, N m s/rad; dimensionless).
    compensation : Compensation
    measured : array_like, shape (4,)
        ``[phi_m, delta_m, phidot_m, deltadot_m]`` as measured (rad, rad/s), ``deltadot_m`` the
        backward difference of ``delta_m``.
    v_m : float
        Measured speed, m/s.
    hand_torque : float
        Measured hand torque, N m.
    motor_limit : float
        The command is clipped to +/- this, N m.
    """
    c = compensation
    x = np.asarray(measured, dtype=float) * c.state_inverse
    F, Gv = interpolate_gains(speeds, F_total, G, float(c.corrected_speed(v_m)))
    T = float(F @ x) + Gv[1] * hand_torque + c.steer_viscous_friction * x[3]
    if c.coulomb_tau:
        T += c.coulomb_tau * math.tanh(x[3] / c.coulomb_width)
    T /= c.motor_torque_gain
    return float(min(max(T, -motor_limit), motor_limit))


@dataclass(frozen=True)
class CompensatedController:
    """The compensated law, linearised at rest, as gains on the *measured* state and speed.

    ``gains(v_m)`` gives ``F'(v_m) = (F_total(v_c) + (c + tau / width) e4) S^-1 / k`` and
    ``G' = G(v_c) / k``, so that a loop which scales the true state by the sensor errors and the
    command by the motor error (e.g. the sampled loop of the diagnosis) runs exactly the
    firmware's law. ``coulomb_slope`` False leaves the tanh term out (for describing-function
    treatments that account for it at an amplitude instead).

    Attributes
    ----------
    table : Controller
        The table's gains as a function of the corrected speed.
    compensation : Compensation
    coulomb_slope : bool
    """

    table: Controller
    compensation: Compensation = field(default_factory=Compensation)
    coulomb_slope: bool = True

    @property
    def sil(self) -> Any:
        """The SIL of the wrapped table (for loops that treat the SIL torque apart), or None."""
        return getattr(self.table, "sil", None)

    def gains(self, speeds: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        c = self.compensation
        v_c = c.corrected_speed(np.asarray(speeds, dtype=float).reshape(-1))
        F, G = self.table.gains(v_c)
        F = np.array(F, dtype=float)
        F[:, 3] += c.steer_viscous_friction + (c.coulomb_tau / c.coulomb_width if self.coulomb_slope else 0.0)
        return F * c.state_inverse / c.motor_torque_gain, np.asarray(G, dtype=float) / c.motor_torque_gain

    def without_coulomb_slope(self) -> CompensatedController:
        return replace(self, coulomb_slope=False)
