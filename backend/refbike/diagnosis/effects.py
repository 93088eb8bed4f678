"""The effect library: unmodelled effects that can explain a mismatch (contract section 4).

Every effect of the contract's vocabulary is a frozen dataclass that carries all the diagnosis
knows about it: its ``name`` and ``parameters`` (contract units), per parameter the hard
``BOUNDS`` (a value outside is refused, and the search fits inside them), the ``START`` of a fit,
the ``PRIOR`` range (literature values, domain brief section 5), the ``BLIND`` range the blind
suite draws a detectable magnitude from, and the ``NEUTRAL`` value at which it does nothing; and
its :meth:`Effect.sentence` for the report.

How each effect acts on the loop: :mod:`refbike.diagnosis.perturbation`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar

from refbike.dynamics.parameters import ParameterSet

from .prior import BOUND_SIGMAS, stated_sigma

__all__ = [
    "Effect", "SteerViscousFriction", "SteerCoulombFriction", "MotorTorqueGain", "ForkEncoderScale",
    "LeanRateGyroScale", "SpeedSensorCalibration", "ControlDelay", "ParameterErrorEffect", "TireLateralSlip",
    "EFFECT_TYPES", "MOTOR_SCOPES", "make_effect",
]

Range = tuple[float, float]

#: what a motor torque factor scales: the whole command, or everything but the SIL torque
MOTOR_SCOPES: tuple[str, ...] = ("all", "except_sil")


def _ranges(ranges: Mapping[str, Range]) -> Mapping[str, Range]:
    return MappingProxyType(dict(ranges))


@dataclass(frozen=True)
class Effect:
    """Base class. Subclasses set the class attributes below and their parameter fields.

    Class attributes (per parameter, contract units)
    ------------------------------------------------
    BOUNDS : hard physical limits; a value outside is refused and a fit stays inside.
    START : where a fit starts.
    PRIOR : the range the literature or the lab's experience makes plausible.
    BLIND : the range the blind suite draws a detectable magnitude from (excludes ``NEUTRAL``).
    NEUTRAL : the value at which the effect does nothing (absent: it has none, e.g. tyre slip).
    LINEAR : True when :class:`EffectLoop` (the linear closed loop) can represent it exactly.
    """

    name: ClassVar[str] = ""
    BOUNDS: ClassVar[Mapping[str, Range]] = MappingProxyType({})
    START: ClassVar[Mapping[str, float]] = MappingProxyType({})
    PRIOR: ClassVar[Mapping[str, Range]] = MappingProxyType({})
    BLIND: ClassVar[Mapping[str, Range]] = MappingProxyType({})
    NEUTRAL: ClassVar[Mapping[str, float]] = MappingProxyType({})
    LINEAR: ClassVar[bool] = True

    def __post_init__(self) -> None:
        for key, value in self.parameters.items():
            lo, hi = self.bounds[key]
            if not (isinstance(value, (int, float)) and math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"{self.name}.{key}: must be within [{lo:g}, {hi:g}], got {value!r}")

    @property
    def parameters(self) -> dict[str, float]:
        """Parameter values in the contract's units."""
        return {k: float(getattr(self, k)) for k in self.BOUNDS}

    @property
    def bounds(self) -> Mapping[str, Range]:
        """Hard physical limits per parameter."""
        return self.BOUNDS

    @property
    def prior(self) -> Mapping[str, Range]:
        """Plausible range per parameter."""
        return self.PRIOR

    def as_dict(self) -> dict[str, Any]:
        """``{"effect": name, "parameters": {...}}`` as in the contract's ranking."""
        return {"effect": self.name, "parameters": self.parameters}

    def sentence(self, nominal: Mapping[str, float]) -> str:
        """What the effect is, in words a lab member reads in the report (``nominal``: the
        nominal plant's values, which a parameter error is stated against)."""
        raise NotImplementedError


@dataclass(frozen=True)
class SteerViscousFriction(Effect):
    """Viscous steer-bearing friction, ``c`` N m s/rad (positive = dissipative)."""

    c: float = 0.0
    name: ClassVar[str] = "steer_viscous_friction"
    BOUNDS: ClassVar[Mapping[str, Range]] = _ranges({"c": (0.0, 3.0)})
    START: ClassVar[Mapping[str, float]] = MappingProxyType({"c": 0.2})
    PRIOR: ClassVar[Mapping[str, Range]] = _ranges({"c": (0.0, 0.5)})  # Moore 2012: 0.34 +/- 0.04
    BLIND: ClassVar[Mapping[str, Range]] = _ranges({"c": (0.15, 0.5)})
    NEUTRAL: ClassVar[Mapping[str, float]] = MappingProxyType({"c": 0.0})

    def sentence(self, nominal: Mapping[str, float]) -> str:
        return f"viscous steer friction of {self.c:.3g} N m s/rad"


@dataclass(frozen=True)
class SteerCoulombFriction(Effect):
    """Coulomb steer friction, ``tau`` N m (torque ``-tau sign(deltadot)``)."""

    tau: float = 0.0
    name: ClassVar[str] = "steer_coulomb_friction"
    BOUNDS: ClassVar[Mapping[str, Range]] = _ranges({"tau": (0.0, 2.0)})
    START: ClassVar[Mapping[str, float]] = MappingProxyType({"tau": 0.1})
    PRIOR: ClassVar[Mapping[str, Range]] = _ranges({"tau": (0.0, 0.3)})  # Moore 2012: 0.15 +/- 0.05
    BLIND: ClassVar[Mapping[str, Range]] = _ranges({"tau": (0.1, 0.3)})
    NEUTRAL: ClassVar[Mapping[str, float]] = MappingProxyType({"tau": 0.0})
    LINEAR: ClassVar[bool] = False

    def sentence(self, nominal: Mapping[str, float]) -> str:
        return f"Coulomb steer friction of {self.tau:.3g} N m"


@dataclass(frozen=True)
class MotorTorqueGain(Effect):
    """Fork motor torque factor ``k`` = applied / commanded, on what ``scope`` says
    (``"all"``: the whole command; ``"except_sil"``: all but the SIL torque)."""

    k: float = 1.0
    scope: str = "all"
    name: ClassVar[str] = "motor_torque_gain"
    BOUNDS: ClassVar[Mapping[str, Range]] = _ranges({"k": (0.3, 2.0)})
    START: ClassVar[Mapping[str, float]] = MappingProxyType({"k": 0.9})
    PRIOR: ClassVar[Mapping[str, Range]] = _ranges({"k": (0.7, 1.3)})
    BLIND: ClassVar[Mapping[str, Range]] = _ranges({"k": (0.75, 0.9)})
    NEUTRAL: ClassVar[Mapping[str, float]] = MappingProxyType({"k": 1.0})

    def __post_init__(self) -> None:
        if self.scope not in MOTOR_SCOPES:
            raise ValueError(f"motor_torque_gain.scope: must be one of {MOTOR_SCOPES}, got {self.scope!r}")
        super().__post_init__()

    def sentence(self, nominal: Mapping[str, float]) -> str:
        what = "the commanded fork torque" if self.scope == "all" else "the fork torque beyond the SIL part"
        return f"a fork motor that applies {self.k:.3g} x {what}"


@dataclass(frozen=True)
class ForkEncoderScale(Effect):
    """Fork encoder scale ``s`` = measured / true (angle and its rate)."""

    s: float = 1.0
    name: ClassVar[str] = "fork_encoder_scale"
    BOUNDS: ClassVar[Mapping[str, Range]] = _ranges({"s": (0.5, 1.5)})
    START: ClassVar[Mapping[str, float]] = MappingProxyType({"s": 0.9})
    PRIOR: ClassVar[Mapping[str, Range]] = _ranges({"s": (0.7, 1.3)})
    BLIND: ClassVar[Mapping[str, Range]] = _ranges({"s": (0.75, 0.9)})
    NEUTRAL: ClassVar[Mapping[str, float]] = MappingProxyType({"s": 1.0})

    def sentence(self, nominal: Mapping[str, float]) -> str:
        return f"a fork encoder that reads {self.s:.3g} x the true angle"


@dataclass(frozen=True)
class LeanRateGyroScale(Effect):
    """Lean-rate gyro scale ``s`` = measured / true."""

    s: float = 1.0
    name: ClassVar[str] = "lean_rate_gyro_scale"
    BOUNDS: ClassVar[Mapping[str, Range]] = _ranges({"s": (0.5, 1.5)})
    START: ClassVar[Mapping[str, float]] = MappingProxyType({"s": 0.95})
    PRIOR: ClassVar[Mapping[str, Range]] = _ranges({"s": (0.8, 1.2)})
    BLIND: ClassVar[Mapping[str, Range]] = _ranges({"s": (0.85, 0.93)})
    NEUTRAL: ClassVar[Mapping[str, float]] = MappingProxyType({"s": 1.0})

    def sentence(self, nominal: Mapping[str, float]) -> str:
        return f"a lean-rate gyro that reads {self.s:.3g} x the true rate"


@dataclass(frozen=True)
class SpeedSensorCalibration(Effect):
    """Wheel speed sensor: ``v_measured = slope v_true + offset`` (offset m/s)."""

    slope: float = 1.0
    offset: float = 0.0
    name: ClassVar[str] = "speed_sensor_calibration"
    BOUNDS: ClassVar[Mapping[str, Range]] = _ranges({"slope": (0.8, 1.25), "offset": (-0.5, 0.5)})
    START: ClassVar[Mapping[str, float]] = MappingProxyType({"slope": 1.02, "offset": 0.0})
    # the thesis's treadmill calibration: slope 1.06619, offset -0.12762 m/s
    PRIOR: ClassVar[Mapping[str, Range]] = _ranges({"slope": (0.9, 1.15), "offset": (-0.3, 0.3)})
    BLIND: ClassVar[Mapping[str, Range]] = _ranges({"slope": (1.04, 1.1), "offset": (-0.15, -0.05)})
    NEUTRAL: ClassVar[Mapping[str, float]] = MappingProxyType({"slope": 1.0, "offset": 0.0})

    def sentence(self, nominal: Mapping[str, float]) -> str:
        return (f"a speed sensor reading {self.slope:.4g} v {self.offset:+.3g} m/s, so the gains are scheduled "
                f"on the wrong speed")


@dataclass(frozen=True)
class ControlDelay(Effect):
    """Transport delay ``tau`` s between sampling the sensors and the motor applying the command."""

    tau: float = 0.0
    name: ClassVar[str] = "control_delay"
    BOUNDS: ClassVar[Mapping[str, Range]] = _ranges({"tau": (0.0, 0.06)})
    START: ClassVar[Mapping[str, float]] = MappingProxyType({"tau": 0.01})
    PRIOR: ClassVar[Mapping[str, Range]] = _ranges({"tau": (0.005, 0.015)})  # a 100 Hz loop
    BLIND: ClassVar[Mapping[str, Range]] = _ranges({"tau": (0.008, 0.02)})
    NEUTRAL: ClassVar[Mapping[str, float]] = MappingProxyType({"tau": 0.0})
    LINEAR: ClassVar[bool] = False

    def sentence(self, nominal: Mapping[str, float]) -> str:
        return f"a control delay of {1000 * self.tau:.3g} ms"


#: plausible range of a parameter error relative to the nominal value
PARAMETER_ERROR_RELATIVE_PRIOR: Range = (0.5, 2.0)


@dataclass(frozen=True)
class ParameterErrorEffect(Effect):
    """The true plant has ``parameter = value`` (SI units); the gains stay designed from nominal.

    Its ranges depend on the nominal plant (:meth:`bounds_for`, :meth:`start_for`,
    :meth:`prior_for`); ``BLIND`` holds, per parameter the blind suite draws, a range of factors
    on the nominal value.
    """

    parameter: str = "IBxx"
    value: float = 0.0
    name: ClassVar[str] = "parameter_error"
    BLIND: ClassVar[Mapping[str, Range]] = _ranges({"IBzz": (1.3, 1.6), "IBxx": (1.3, 1.6), "IFyy": (0.7, 0.85)})

    def __post_init__(self) -> None:
        if not (isinstance(self.value, (int, float)) and math.isfinite(self.value)):
            raise ValueError(f"parameter_error.{self.parameter}: must be a finite number, got {self.value!r}")

    @property
    def parameters(self) -> dict[str, float]:
        return {self.parameter: float(self.value)}

    @staticmethod
    def bounds_for(nominal: ParameterSet, parameter: str) -> Range:
        """Hard limits of the value: :data:`~refbike.diagnosis.prior.BOUND_SIGMAS` x the
        parameter's stated uncertainty (the fit's Gaussian prior, not this bound, keeps it near
        the stated value, so a value beyond 2 sigma can be found and flagged), else +/- 30 % of
        nominal; a mass, a radius or an inertia other than a product of inertia stays above
        0.1 x its nominal magnitude."""
        value = nominal[parameter]
        sigma = stated_sigma(nominal, parameter)
        if sigma is not None:
            minus, plus = sigma
            lo, hi = value - BOUND_SIGMAS * minus, value + BOUND_SIGMAS * plus
        else:
            lo, hi = sorted((0.7 * value, 1.3 * value))
        positive = parameter.startswith(("m", "I")) and not parameter.endswith("xz") or parameter in ("w", "rR", "rF")
        if positive:
            lo = max(lo, 0.1 * abs(value))
        if lo == hi:
            lo, hi = value - 0.01, value + 0.01
        return lo, hi

    @classmethod
    def start_for(cls, nominal: ParameterSet, parameter: str) -> float:
        """Where a fit starts: the nominal value (inside the bounds)."""
        lo, hi = cls.bounds_for(nominal, parameter)
        return min(max(nominal[parameter], lo), hi)

    def prior_for(self, nominal: ParameterSet) -> dict[str, Range]:
        """Plausible range of ``value`` given the nominal plant (0.5x to 2x nominal)."""
        lo, hi = sorted(nominal[self.parameter] * f for f in PARAMETER_ERROR_RELATIVE_PRIOR)
        return {self.parameter: (lo, hi)}

    @property
    def bounds(self) -> Mapping[str, Range]:
        raise TypeError("parameter_error: bounds depend on the nominal plant; use bounds_for(nominal, parameter)")

    @property
    def prior(self) -> Mapping[str, Range]:
        raise TypeError("parameter_error: the prior depends on the nominal plant; use prior_for(nominal)")

    def sentence(self, nominal: Mapping[str, float]) -> str:
        return f"{self.parameter} = {self.value:.4g} instead of {nominal[self.parameter]:.4g}"


@dataclass(frozen=True)
class TireLateralSlip(Effect):
    """Tyre lateral slip with a first-order relaxation.

    ``relaxation_length`` m, ``cornering_stiffness`` 1/rad (normalised by the normal load:
    0.15-0.35 per degree = 8.6-20 per rad).
    """

    relaxation_length: float = 0.2
    cornering_stiffness: float = 14.0
    name: ClassVar[str] = "tire_lateral_slip"
    BOUNDS: ClassVar[Mapping[str, Range]] = _ranges({"relaxation_length": (0.02, 0.6), "cornering_stiffness": (3.0, 60.0)})
    START: ClassVar[Mapping[str, float]] = MappingProxyType({"relaxation_length": 0.1, "cornering_stiffness": 14.0})
    PRIOR: ClassVar[Mapping[str, Range]] = _ranges(
        {"relaxation_length": (0.175, 0.3), "cornering_stiffness": (0.15 * 180 / math.pi, 0.35 * 180 / math.pi)})
    # cornering stiffness: the literature's 0.15-0.35 per degree. Relaxation lengths above ~0.15 m
    # make this rig's SIL loop wobble (~11 Hz) at 1.5 m/s, so such a bike could not be recorded
    # there: the blind suite draws from the lengths the trials can run with.
    BLIND: ClassVar[Mapping[str, Range]] = _ranges({"relaxation_length": (0.06, 0.14), "cornering_stiffness": (8.6, 20.0)})
    LINEAR: ClassVar[bool] = False

    def sentence(self, nominal: Mapping[str, float]) -> str:
        return (f"tyres that slip sideways (relaxation length {self.relaxation_length:.3g} m, cornering "
                f"stiffness {self.cornering_stiffness:.3g} per rad of slip, i.e. "
                f"{self.cornering_stiffness * math.pi / 180:.3g} per degree)")


EFFECT_TYPES: Mapping[str, type[Effect]] = MappingProxyType({cls.name: cls for cls in (
    SteerViscousFriction, SteerCoulombFriction, MotorTorqueGain, ForkEncoderScale, LeanRateGyroScale,
    SpeedSensorCalibration, ControlDelay, ParameterErrorEffect, TireLateralSlip)})


def make_effect(name: str, parameters: Mapping[str, float], *, scope: str = "all") -> Effect:
    """Build an effect from the contract's ``{"effect": name, "parameters": {...}}`` form.

    ``scope`` is for ``motor_torque_gain`` only (see :class:`MotorTorqueGain`).

    Examples
    --------
    >>> make_effect("parameter_error", {"IBxx": 2.0}).parameters
    {'IBxx': 2.0}
    """
    if name not in EFFECT_TYPES:
        raise ValueError(f"effect: unknown {name!r} (known: {', '.join(EFFECT_TYPES)})")
    if name == "parameter_error":
        if len(parameters) != 1:
            raise ValueError(f"parameter_error: needs exactly one parameter, got {dict(parameters)}")
        (key, value), = parameters.items()
        return ParameterErrorEffect(parameter=key, value=float(value))
    cls = EFFECT_TYPES[name]
    unknown = set(parameters) - set(cls.BOUNDS)
    if unknown:
        raise ValueError(f"{name}: unknown parameter(s) {sorted(unknown)} (known: {', '.join(cls.BOUNDS)})")
    values = {k: float(v) for k, v in parameters.items()}
    if cls is MotorTorqueGain:
        return MotorTorqueGain(**values, scope=scope)
    if scope != "all":
        raise ValueError(f"{name}: only motor_torque_gain takes a scope, got {scope!r}")
    return cls(**values)
