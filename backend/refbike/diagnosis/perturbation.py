"""What a hypothesis's effects do to the loop, folded into one set of numbers.

:func:`perturbation` folds a list of effects (:mod:`refbike.diagnosis.effects`) into one
:class:`Perturbation`, which both the linear loop (:class:`EffectLoop`) and the sampled simulator
(:mod:`refbike.diagnosis.simulate`) apply, so the two cannot disagree.

How each effect acts (``x = [phi, delta, phidot, deltadot]``, ``b`` the steer column of ``B``):

- ``steer_viscous_friction`` c: steer torque ``-c deltadot`` on the true plant (``A += b [0,0,0,-c]``).
- ``steer_coulomb_friction`` tau: ``-tau sign(deltadot)``; nonlinear, simulator only.
- ``motor_torque_gain`` k: applied fork torque = k x commanded (the whole controller output, or
  with ``scope="except_sil"`` all but the SIL torque).
- ``fork_encoder_scale`` s: the controller sees (and the log holds) ``s delta`` and ``s deltadot``.
- ``lean_rate_gyro_scale`` s: the controller sees (and the log holds) ``s phidot``.
- ``speed_sensor_calibration`` slope, offset: gains scheduled on ``slope v + offset``.
- ``control_delay`` tau: the command reaches the motor tau s late; simulator only (a linear
  approximation, e.g. Pade, is still to do).
- ``parameter_error`` {name: value} (:class:`ParameterErrorEffect`): the *true* plant has that
  value; the controller's gains stay designed from the nominal plant, so the error corrupts the matching exactly as on the bike.
- ``tire_lateral_slip`` relaxation_length, cornering_stiffness: the true plant is the bicycle with
  lateral tyre forces of :mod:`refbike.dynamics.tyres` (four more states: sideways speed, yaw
  rate and the two tyre forces); the controller still reads the four Whipple states. Sampled loop
  and simulator only (:class:`EffectLoop` keeps the Whipple plant).

:func:`plant_state_space` gives the true plant of a perturbation at one speed for both the
sampled loop and the simulator; its first four states are always ``[phi, delta, phidot, deltadot]``.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from refbike.dynamics.controllers import Controller
from refbike.dynamics.parameters import ParameterSet
from refbike.dynamics.tyres import LateralMatrices, lateral_matrices, slip_state_space
from refbike.dynamics.whipple import BenchmarkMatrices, benchmark_matrices, state_space

from .effects import (
    ControlDelay,
    Effect,
    ForkEncoderScale,
    LeanRateGyroScale,
    MotorTorqueGain,
    ParameterErrorEffect,
    SpeedSensorCalibration,
    SteerCoulombFriction,
    SteerViscousFriction,
    TireLateralSlip,
)

__all__ = ["Perturbation", "perturbation", "plant_state_space", "plant_state_spaces", "EffectLoop"]


@dataclass(frozen=True)
class Perturbation:
    """All effects of a hypothesis folded into one set of numbers (neutral = nominal model).

    Attributes
    ----------
    plant_changes : dict of str to float
        True-plant parameter values that differ from nominal (SI units).
    viscous : float
        Added steer viscous friction, N m s/rad.
    coulomb : float
        Coulomb steer friction, N m.
    motor_gain : float
        Applied / commanded fork torque.
    fork_scale, gyro_scale : float
        Measured / true fork angle (and rate) and lean rate.
    speed_slope, speed_offset : float
        ``v_measured = slope v + offset`` (offset m/s).
    delay : float
        Command transport delay, s.
    tyre : tuple of float or None
        ``(relaxation_length m, cornering_stiffness 1/rad)`` when the tyres slip, else None.
    """

    plant_changes: Mapping[str, float] = field(default_factory=dict)
    viscous: float = 0.0
    coulomb: float = 0.0
    motor_gain: float = 1.0
    fork_scale: float = 1.0
    gyro_scale: float = 1.0
    speed_slope: float = 1.0
    speed_offset: float = 0.0
    delay: float = 0.0
    tyre: tuple[float, float] | None = None

    @property
    def sensor_scale(self) -> NDArray[np.float64]:
        """Measured / true per state ``[phi, delta, phidot, deltadot]``."""
        return np.array([1.0, self.fork_scale, self.gyro_scale, self.fork_scale])

    def measured_speed(self, v: ArrayLike) -> NDArray[np.float64]:
        """Speed the gains are scheduled on, m/s."""
        return self.speed_slope * np.asarray(v, dtype=float) + self.speed_offset

    def true_plant(self, nominal: ParameterSet) -> ParameterSet:
        """The bicycle as it really is (memoised: a parameter set is immutable, and building and
        checking one costs more than a loop's prediction)."""
        if not self.plant_changes:
            return nominal
        key = (id(nominal), tuple(sorted(self.plant_changes.items())))
        hit = _TRUE_PLANTS.get(key)
        if hit is None or hit[0] is not nominal:
            hit = (nominal, nominal.with_values(self.plant_changes, name=f"{nominal.name} with parameter errors"))
            _TRUE_PLANTS[key] = hit
            if len(_TRUE_PLANTS) > 512:
                _TRUE_PLANTS.popitem(last=False)
        else:
            _TRUE_PLANTS.move_to_end(key)
        return hit[1]


#: memo of :meth:`Perturbation.true_plant` by nominal plant (identity; each entry holds it, so
#: its id is not reused meanwhile) and parameter changes
_TRUE_PLANTS: OrderedDict[tuple[int, tuple[tuple[str, float], ...]], tuple[ParameterSet, ParameterSet]] = OrderedDict()


def perturbation(effects: Sequence[Effect]) -> Perturbation:
    """Fold effects into one :class:`Perturbation` (repeated kinds combine: frictions add, scales multiply).

    Raises
    ------
    ValueError
        For two ``tire_lateral_slip`` effects (a bicycle has one pair of tyres).
    """
    changes: dict[str, float] = {}
    tyre: tuple[float, float] | None = None
    out: dict[str, float] = dict(viscous=0.0, coulomb=0.0, motor_gain=1.0, fork_scale=1.0, gyro_scale=1.0,
                                 speed_slope=1.0, speed_offset=0.0, delay=0.0)
    for e in effects:
        if isinstance(e, SteerViscousFriction):
            out["viscous"] += e.c
        elif isinstance(e, SteerCoulombFriction):
            out["coulomb"] += e.tau
        elif isinstance(e, MotorTorqueGain):
            out["motor_gain"] *= e.k
        elif isinstance(e, ForkEncoderScale):
            out["fork_scale"] *= e.s
        elif isinstance(e, LeanRateGyroScale):
            out["gyro_scale"] *= e.s
        elif isinstance(e, SpeedSensorCalibration):
            out["speed_offset"] = e.slope * out["speed_offset"] + e.offset
            out["speed_slope"] *= e.slope
        elif isinstance(e, ControlDelay):
            out["delay"] += e.tau
        elif isinstance(e, ParameterErrorEffect):
            changes[e.parameter] = float(e.value)
        elif isinstance(e, TireLateralSlip):
            if tyre is not None:
                raise ValueError("tire_lateral_slip: given twice; a hypothesis has one tyre model")
            tyre = (float(e.relaxation_length), float(e.cornering_stiffness))
        else:
            raise TypeError(f"effects: {e!r} is not an Effect")
    return Perturbation(plant_changes=MappingProxyType(changes), tyre=tyre, **out)


_MATRICES: OrderedDict[tuple[int, tuple[tuple[str, float], ...]], tuple[ParameterSet, BenchmarkMatrices, list[LateralMatrices], dict[Any, Any]]] = OrderedDict()


def _true_matrices(nominal: ParameterSet, p: Perturbation) -> tuple[BenchmarkMatrices, Callable[[], LateralMatrices], dict[Any, Any]]:
    """The true plant's matrices, memoised: a fit evaluates the same plant at every speed and
    frequency, and building and checking the parameter set costs more than the loop itself.
    The third item memoises the plant's state space per speed and tyre."""
    key = (id(nominal), tuple(sorted(p.plant_changes.items())))
    hit = _MATRICES.get(key)
    if hit is None or hit[0] is not nominal:
        true = p.true_plant(nominal)
        hit = (nominal, benchmark_matrices(true), [], {})
        _MATRICES[key] = hit
        if len(_MATRICES) > 512:
            _MATRICES.popitem(last=False)
    else:
        _MATRICES.move_to_end(key)
    entry = hit

    def lateral() -> LateralMatrices:
        if not entry[2]:
            entry[2].append(lateral_matrices(p.true_plant(nominal)))
        return entry[2][0]
    return entry[1], lateral, entry[3]


def plant_state_space(nominal: ParameterSet, p: Perturbation, speed: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The true open-loop plant of a perturbation at one true speed (viscous friction included).

    Parameters
    ----------
    nominal : ParameterSet
    p : Perturbation
    speed : float
        True speed, m/s.

    Returns
    -------
    A : ndarray (n, n)
        ``n = 4`` (Whipple) or 8 (with tyre slip); the first four states are
        ``[phi, delta, phidot, deltadot]``.
    B : ndarray (n, 2)
        Input ``[T_phi, T_delta]``, N m.
    """
    mats, lateral, memo = _true_matrices(nominal, p)
    key = (float(speed), p.tyre)
    hit = memo.get(key)
    if hit is None:
        if p.tyre is None:
            A, B = state_space(mats, np.array([float(speed)]))
            hit = (A[0].copy(), np.asarray(B).reshape(4, 2).copy())
        else:
            hit = slip_state_space(lateral(), float(speed), *p.tyre)
        if len(memo) > 256:
            memo.clear()
        memo[key] = hit
    A, B = hit[0].copy(), hit[1].copy()
    A[:, 3] -= B[:, 1] * p.viscous
    return A, B


def plant_state_spaces(nominal: ParameterSet, p: Perturbation, speeds: Sequence[float]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`plant_state_space` at each of ``speeds`` (true, m/s): ``A (k, n, n)``, ``B (k, n, 2)``."""
    mats, _, memo = _true_matrices(nominal, p)
    key = ("stack", tuple(float(v) for v in speeds), p.tyre)
    hit = memo.get(key)
    if hit is None:
        if p.tyre is None:
            A, B = state_space(mats, np.asarray(key[1]))
            hit = (A, np.broadcast_to(np.asarray(B).reshape(4, 2), A.shape[:1] + (4, 2)).copy())
        else:
            pairs = [plant_state_space(nominal, replace(p, viscous=0.0), v) for v in key[1]]
            hit = (np.stack([a for a, _ in pairs]), np.stack([b for _, b in pairs]))
        if len(memo) > 256:
            memo.clear()
        memo[key] = hit
    A, B = hit[0].copy(), hit[1]
    A[:, :, 3] -= B[:, :, 1] * p.viscous
    return A, B.copy()


@dataclass(frozen=True)
class EffectLoop:
    """The linear closed loop with the linear effects of a :class:`Perturbation`.

    ``x' = (A_true - b c e4' + k b F(v_m) S) x + B [[1, 0], k G(v_m)] [T_phi, T_hand]`` with ``S``
    the sensor scales and ``v_m`` the measured speed. Same interface as
    :class:`~refbike.dynamics.closed_loop.ClosedLoop` (``matrices``, call), so
    :func:`~refbike.dynamics.closed_loop.frequency_response` and
    :func:`~refbike.dynamics.modes.eigen_sweep` accept it. Coulomb friction, delay and tyre slip
    are ignored here (``strict=True`` refuses them instead).

    Attributes
    ----------
    nominal : ParameterSet
        The model the controller was designed from.
    controller : Controller
        Gains designed from ``nominal`` (e.g. ``SilOnly`` or ``ModelMatching(nominal, ...)``).
    perturbation : Perturbation
    strict : bool
    """

    nominal: ParameterSet
    controller: Controller
    perturbation: Perturbation = field(default_factory=Perturbation)
    strict: bool = False

    def __post_init__(self) -> None:
        p = self.perturbation
        if self.strict and (p.coulomb != 0.0 or p.delay != 0.0 or p.tyre is not None):
            raise ValueError("EffectLoop: Coulomb friction, delay and tyre slip need the sampled loop or the simulator")
        object.__setattr__(self, "_true", p.true_plant(self.nominal))

    @property
    def true_plant(self) -> ParameterSet:
        """The plant with the parameter errors applied."""
        return self._true  # type: ignore[attr-defined,no-any-return]

    def matrices(self, speeds: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(A_cl (n, 4, 4), B_cl (n, 4, 2))`` at true speeds (m/s), input ``[T_phi, T_hand]``."""
        p = self.perturbation
        v = np.asarray(speeds, dtype=float).reshape(-1)
        A, B = state_space(_true_matrices(self.nominal, p)[0], v)  # the true plant's matrices, memoised
        F, G = self.controller.gains(p.measured_speed(v))
        row = p.motor_gain * F * p.sensor_scale
        row[:, 3] -= p.viscous
        b = B[..., :, 1:2]
        A_cl = A + b * row[..., None, :]
        mix = np.zeros(G.shape[:-1] + (2, 2))
        mix[..., 0, 0] = 1.0
        mix[..., 1, :] = p.motor_gain * G
        return A_cl, B @ mix

    def __call__(self, speeds: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.matrices(speeds)[0]
