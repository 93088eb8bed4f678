"""The simulated bicycle: the linear Whipple plant sampled at 100 Hz with zero-order hold.

Off (``ControllerMode.SIL``): T_delta = T_sil + T_hand (the hand torque passes one to one).
On (``ControllerMode.TABLE``): the firmware law of the active gain table (``DeviceImage.fork_torque``:
F(v) . x + G(v)[1] T_hand, with the compensation block when the table has one).
T_sil = k_low (v_avg - v) phidot for v < v_avg, k_high (v - v_avg) phi otherwise. As on the
bike, the controller's fork rate is the backward difference of the measured fork angle and the
gains are scheduled on the measured speed.

The bike can carry *concealed effects* from the diagnosis's effect library
(:mod:`refbike.diagnosis.effects`, the same as its synthetic-experiment generator): sensor and
speed-sensor errors act on what the controller reads and the log holds, the motor factor and
the delay on the applied torque, friction, parameter errors and tyre slip on the plant. With
delay or Coulomb friction the plant is integrated in ``substeps`` sub-intervals per loop.
"""

from __future__ import annotations

import math
import os
import threading
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from device_bridge.messages import ControllerMode
from device_bridge.table import DeviceImage
from refbike.dynamics.controllers import THESIS_SIL

__all__ = ["SilGains", "SimulatedBicycle", "default_plant_path"]

IMU_HEIGHT_M = 1.0  # height of the lateral accelerometer above the ground contact line


def default_plant_path() -> Path:
    """The thesis bicycle shipped with the package (``simbike/default_plant.json``)."""
    return Path(str(resources.files("device_bridge.simbike").joinpath("default_plant.json")))


@dataclass(frozen=True)
class SilGains:
    """Steer-into-lean controller: v_avg m/s, k_low N m s/rad per m/s, k_high N m/rad per m/s."""

    v_avg: float = THESIS_SIL.v_avg
    k_low: float = THESIS_SIL.k_low
    k_high: float = THESIS_SIL.k_high

    def torque(self, speed: float, state: NDArray[np.float64]) -> float:
        """SIL steer torque, N m, at ``speed`` (m/s) for state x = [phi, delta, phidot, deltadot]."""
        if speed < self.v_avg:
            return self.k_low * (self.v_avg - speed) * float(state[2])
        return self.k_high * (speed - self.v_avg) * float(state[0])


@dataclass
class _Perturbation:
    kind: str  # "impulse" (lean torque) or "sine" (hand torque)
    amplitude: float  # N m
    frequency: float  # Hz (sine only)
    start: float  # s, simulation time
    duration: float  # s

    def torque(self, t: float) -> float:
        if not self.start <= t < self.start + self.duration:
            return 0.0
        if self.kind == "impulse":
            return self.amplitude
        return self.amplitude * math.sin(2 * math.pi * self.frequency * (t - self.start))


class SimulatedBicycle:
    """Plant, sensors and perturbations of the simulated bike.

    Parameters
    ----------
    plant_path : str or PathLike, optional
        Parameter-set JSON (contracts section 1); default: the shipped thesis bicycle.
    speed : float
        Treadmill speed, m/s.
    sample_time : float
        Loop period, s.
    sil : SilGains
    noise_std : float
        Standard deviation of white noise added to the logged angles and rates (rad, rad/s).
    seed : int
    effects : sequence of refbike.diagnosis.effects.Effect
        Concealed effects (none: the nominal bike).
    substeps : int
        Integration sub-intervals per loop when the effects include a delay or Coulomb friction.
    motor_limit : float
        Largest fork torque the motor applies, N m.
    coulomb_eps : float
        Smoothing rate of Coulomb friction, rad/s (as the diagnosis's simulator).
    """

    def __init__(
        self,
        plant_path: str | os.PathLike[str] | None = None,
        *,
        speed: float = 4.0,
        sample_time: float = 0.01,
        sil: SilGains = SilGains(),
        noise_std: float = 0.0,
        seed: int = 0,
        effects: Sequence[Any] = (),
        substeps: int = 10,
        motor_limit: float = math.inf,
        coulomb_eps: float = 0.02,
    ) -> None:
        from refbike.dynamics.parameters import load_parameter_set
        from refbike.dynamics.whipple import state_space

        self.perturbation: Any = None
        if effects:  # the diagnosis's own effect library, so the concealed truth means what a diagnosis reports
            from refbike.diagnosis.perturbation import perturbation

            self.perturbation = perturbation(list(effects))
        p = self.perturbation
        self.substeps = int(substeps) if p is not None and (p.delay > 0 or p.coulomb > 0) else 1
        if self.substeps < 1:
            raise ValueError(f"substeps: must be >= 1, got {substeps}")
        self.motor_limit = float(motor_limit)
        self.coulomb_eps = float(coulomb_eps)
        self._commands: deque[float] = deque()  # issued commands per substep, waiting out the delay
        self._previous_fork = 0.0

        self._state_space = state_space
        self.params = load_parameter_set(plant_path or default_plant_path())
        self.sample_time = sample_time
        self.sil = sil
        self.noise_std = noise_std
        self.rng = np.random.default_rng(seed)
        self.x = np.zeros(4 if p is None or p.tyre is None else 8)
        self.t = 0.0
        self.speed = speed
        self.perturbations: list[_Perturbation] = []
        self._perturbation_lock = threading.Lock()  # the CLI adds pushes from another thread
        self._discrete: dict[float, tuple[NDArray[np.float64], ...]] = {}

    def set_speed(self, speed: float) -> None:
        """Treadmill speed, m/s (the plant is re-discretised on the next step)."""
        self.speed = float(speed)

    def impulse(self, amplitude: float, duration: float = 0.1) -> None:
        """A lateral push: lean torque ``amplitude`` N m for ``duration`` s, starting now."""
        with self._perturbation_lock:
            self.perturbations.append(_Perturbation("impulse", amplitude, 0.0, self.t, duration))

    def sine(self, amplitude: float, frequency: float, duration: float) -> None:
        """Hand torque ``amplitude`` sin(2 pi ``frequency`` t) N m for ``duration`` s."""
        with self._perturbation_lock:
            self.perturbations.append(_Perturbation("sine", amplitude, frequency, self.t, duration))

    def _matrices(self) -> tuple[NDArray[np.float64], ...]:
        key = round(self.speed, 6)
        if key not in self._discrete:
            if self.perturbation is None:
                A, B = self._state_space(self.params, [key])
                A, B = A[0], np.asarray(B).reshape(4, 2)
            else:
                from refbike.diagnosis.perturbation import plant_state_space

                A, B = plant_state_space(self.params, self.perturbation, key)
            n, m = A.shape[0], B.shape[1]
            block = np.zeros((n + m, n + m))
            block[:n, :n], block[:n, n:] = A, B
            phi = expm(block * self.sample_time / self.substeps)
            self._discrete[key] = (A, B, phi[:n, :n], phi[:n, n:])
        return self._discrete[key]

    def step(self, mode: ControllerMode, table: DeviceImage | None) -> tuple[float, ...]:
        """Run one loop: sense, command, log, advance by one sample.

        Returns
        -------
        tuple of 13 float
            The Teensy log row of this loop (``messages.TELEMETRY_COLUMNS``).
        """
        A, B, Ad, Bd = self._matrices()
        p = self.perturbation
        t = self.t
        with self._perturbation_lock:
            self.perturbations = [q for q in self.perturbations if t < q.start + q.duration]
            current = list(self.perturbations)
        lean_torque = sum(q.torque(t) for q in current if q.kind == "impulse")
        hand_torque = sum(q.torque(t) for q in current if q.kind == "sine")
        noise = self.rng.normal(0.0, self.noise_std, 4) if self.noise_std > 0 else np.zeros(4)
        scale = np.ones(4) if p is None else p.sensor_scale
        measured = scale * self.x[:4] + noise
        measured[3] = (measured[1] - self._previous_fork) / self.sample_time  # backward difference, as the firmware
        self._previous_fork = float(measured[1])
        v_meas = self.speed if p is None else float(p.measured_speed(self.speed))
        sil_torque = self.sil.torque(v_meas, measured)
        if mode == ControllerMode.TABLE and table is not None:
            fork_torque = table.fork_torque(v_meas, measured, hand_torque, self.motor_limit)
        else:
            fork_torque = float(np.clip(sil_torque + hand_torque, -self.motor_limit, self.motor_limit))
        applied = fork_torque if p is None else p.motor_gain * fork_torque
        delay_steps = 0 if p is None else int(round(p.delay * self.substeps / self.sample_time))
        xdot = A @ self.x + B @ np.array([lean_torque, applied])
        for _ in range(self.substeps):
            self._commands.append(applied)
            u_fork = self._commands.popleft() if len(self._commands) > delay_steps else 0.0
            if p is not None and p.coulomb:
                u_fork -= p.coulomb * math.tanh(self.x[3] / self.coulomb_eps)
            self.x = Ad @ self.x + Bd @ np.array([lean_torque, u_fork])
        y_acceleration = self.params.values["g"] * self.x[0] + IMU_HEIGHT_M * xdot[2]
        row = (
            sil_torque, v_meas, measured[0], measured[2], 0.0, measured[1], measured[3],
            lean_torque, hand_torque, 0.0, y_acceleration, fork_torque, 0.0,
        )  # fmt: skip
        self.t = t + self.sample_time
        return tuple(float(value) for value in row)
