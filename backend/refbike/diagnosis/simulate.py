"""Sampled simulation of a trial: the firmware's control law at 100 Hz with zero-order hold.

The continuous true plant (nominal + parameter errors + viscous steer friction, and the tyre
states when the tyres slip) is integrated
exactly between control samples, in ``substeps`` equal sub-intervals (exact discretisation of
the augmented matrix ``[[A, B], [0, 0]]`` with :func:`scipy.linalg.expm`). Every ``1/rate`` s the
controller reads the *measured* signals (sensor scales, noise) and computes the fork command
from gains scheduled on the *measured* speed; the command is held and reaches the motor
``delay`` s later (resolved to the substep grid, 1 ms by default), scaled by the motor torque
gain. Coulomb steer friction ``-tau tanh(deltadot / eps)`` is added per substep from the state
at the substep's start (keep ``eps / substep`` moderate; the defaults are stable to 1 N m).

The push of an impulse trial is a short lean-torque pulse; it is *not* measured (the logged
``lean_torque`` is zero as on the bike), so the controller's ``g1 T_phi`` term sees zero, and
``y_acceleration`` carries the push (force over total mass, plus noise) so segmentation finds it.
``hand_angle`` is logged as the measured fork angle (the handlebar follows the fork) and
``command_hand`` as zero.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from refbike.dynamics.controllers import Controller
from refbike.dynamics.parameters import ParameterSet
from refbike.dynamics.whipple import benchmark_matrices
from refbike.trials.recording import TEENSY_COLUMNS, Recording, TrialMetadata
from refbike.trials.teensy_writer import format_teensy_log, write_teensy_log  # the simulated bike's log, in the one format

from .perturbation import Perturbation, plant_state_space

__all__ = ["NoiseModel", "QUIET", "simulate", "impulse_trial", "sine_trial", "format_teensy_log", "write_teensy_log"]

TorqueInput = Callable[[NDArray[np.float64]], NDArray[np.float64]]


@dataclass(frozen=True)
class NoiseModel:
    """White measurement noise, standard deviations in the columns' SI units.

    Defaults resemble the thesis's Teensy logs (lean rate about 0.014 rad/s).
    """

    lean_angle: float = 0.001
    lean_rate: float = 0.014
    fork_angle: float = 0.0005
    speed: float = 0.01
    hand_torque: float = 0.015
    x_acceleration: float = 0.4
    y_acceleration: float = 0.5


#: no noise at all (for tests against the linear model)
QUIET = NoiseModel(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def _discretise(A: NDArray[np.float64], B: NDArray[np.float64], dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    n, m = B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = A
    aug[:n, n:] = B
    E = expm(aug * dt)
    return E[:n, :n], E[:n, n:]


def simulate(nominal: ParameterSet, controller: Controller, speed: float, duration_s: float, *,
             perturbation: Perturbation | None = None, lean_torque: TorqueInput | None = None,
             hand_torque: TorqueInput | None = None, rate_hz: float = 100.0, substeps: int = 10,
             fork_rate_source: str = "exact", coulomb_eps: float = 0.02, noise: NoiseModel = NoiseModel(),
             seed: int | None = 0, metadata: TrialMetadata | None = None, name: str = "") -> Recording:
    """Simulate one trial and return it as a recording in the Teensy log columns.

    Parameters
    ----------
    nominal : ParameterSet
        The model the controller was designed from; the true plant is ``nominal`` with the
        perturbation's parameter errors.
    controller : Controller
        E.g. ``SilOnly(sil)`` or ``ModelMatching(nominal, reference, sil)``.
    speed : float
        True (treadmill) speed, m/s.
    duration_s : float
        Length of the trial, s.
    perturbation : Perturbation, optional
        The unmodelled effects (see :func:`refbike.diagnosis.perturbation.perturbation`).
    lean_torque, hand_torque : callable, optional
        True lean torque (unmeasured push) and the rider's hand torque (measured) as functions of
        time (s -> N m, vectorised).
    rate_hz : float
        Control loop and log rate, Hz.
    substeps : int
        Integration sub-intervals per sample (delay and Coulomb friction resolution).
    fork_rate_source : {"exact", "backward_difference"}
        What the controller uses as fork rate: the (scaled, noisy) true rate, or the backward
        difference of the measured angle as logged.
    coulomb_eps : float
        Smoothing rate of the Coulomb friction, rad/s.
    noise : NoiseModel
    seed : int or None
        Noise seed.

    Returns
    -------
    Recording
        All 13 Teensy columns rounded to 5 decimals, at ``rate_hz``.
    """
    if fork_rate_source not in ("exact", "backward_difference"):
        raise ValueError(f"fork_rate_source: must be 'exact' or 'backward_difference', got {fork_rate_source!r}")
    p = perturbation or Perturbation()
    rng = np.random.default_rng(seed)
    true_plant = p.true_plant(nominal)
    A, B = plant_state_space(nominal, p, speed)
    T = 1.0 / rate_hz
    dt = T / substeps
    Phi, Gam = _discretise(A, B, dt)

    v_meas = float(p.measured_speed(speed))
    F, G = controller.gains(np.array([v_meas]))
    F, G = F[0], G[0]
    sil = getattr(controller, "sil", None)
    F_sil = sil.feedback(np.array([v_meas]))[0] if sil is not None else np.zeros(4)
    scale = p.sensor_scale

    n = int(round(duration_s * rate_hz))
    t = np.arange(n) * T
    t_sub = np.arange(n * substeps) * dt
    mid = t_sub + dt / 2
    T_phi = lean_torque(mid) if lean_torque is not None else np.zeros_like(mid)
    hand_true = hand_torque(t) if hand_torque is not None else np.zeros(n)
    delay_steps = int(round(p.delay / dt))

    noise_std = np.array([noise.lean_angle, noise.fork_angle, noise.lean_rate, 0.0])
    meas_noise = rng.standard_normal((n, 4)) * noise_std
    if fork_rate_source == "exact":
        meas_noise[:, 3] = rng.standard_normal(n) * noise.fork_angle * rate_hz / 10
    hand_meas = hand_true + rng.standard_normal(n) * noise.hand_torque

    measured = np.zeros((n, 4))
    command = np.zeros(n)
    x = np.zeros(A.shape[0])

    def measure(k: int) -> None:
        xm = scale * x[:4] + meas_noise[k]
        if fork_rate_source == "backward_difference":
            xm[3] = (xm[1] - measured[k - 1, 1]) * rate_hz if k else 0.0
        measured[k] = xm
        command[k] = F @ xm + G[1] * hand_meas[k]  # the push is unmeasured: lean_torque reads 0

    if p.coulomb:
        # the friction depends on the fork rate within the sample: step every substep
        issued = np.zeros(n * substeps)  # command in force at each substep before the delay
        for k in range(n):
            measure(k)
            issued[k * substeps:(k + 1) * substeps] = command[k]
            for j in range(k * substeps, (k + 1) * substeps):
                src = j - delay_steps
                u_delta = p.motor_gain * issued[src] if src >= 0 else 0.0
                u_delta -= p.coulomb * np.tanh(x[3] / coulomb_eps)
                x = Phi @ x + Gam @ np.array([T_phi[j], u_delta])
    else:
        # linear: one step per sample. Substep i's input reaches the sample's end through
        # Phi^(substeps-1-i); the fork torque of substep i is the command issued delay_steps
        # substeps earlier, that of sample k + (i - delay_steps) // substeps
        powers = [np.eye(A.shape[0])]
        for _ in range(substeps):
            powers.append(Phi @ powers[-1])
        W = np.stack([powers[substeps - 1 - i] @ Gam for i in range(substeps)])  # (substeps, nx, 2)
        pushed = T_phi.reshape(n, substeps) @ W[:, :, 0]  # (n, nx): the push's part of each step
        lags: dict[int, NDArray[np.float64]] = {}
        for i in range(substeps):
            lag = (i - delay_steps) // substeps
            lags[lag] = lags.get(lag, 0.0) + p.motor_gain * W[i, :, 1]
        step = powers[substeps]
        for k in range(n):
            measure(k)
            x = step @ x + pushed[k]
            for lag, w in lags.items():
                if k + lag >= 0:
                    x = x + w * command[k + lag]

    fork_meas = measured[:, 1]
    fork_rate_log = np.concatenate([[0.0], np.diff(fork_meas) * rate_hz])
    m_total = sum(true_plant[k] for k in ("mR", "mB", "mH", "mF"))
    push = T_phi.reshape(n, substeps).mean(axis=1)
    cols = {
        "sil_command": measured @ F_sil,
        "speed": v_meas + rng.standard_normal(n) * noise.speed,
        "lean_angle": measured[:, 0],
        "lean_rate": measured[:, 2],
        "hand_angle": fork_meas,
        "fork_angle": fork_meas,
        "fork_rate": fork_rate_log,
        "lean_torque": np.zeros(n),
        "hand_torque": hand_meas,
        "x_acceleration": rng.standard_normal(n) * noise.x_acceleration,
        "y_acceleration": push / m_total + rng.standard_normal(n) * noise.y_acceleration,
        "command_fork": command,
        "command_hand": np.zeros(n),
    }
    cols = {c: np.round(cols[c], 5) + 0.0 for c in TEENSY_COLUMNS}
    return Recording.from_arrays(rate_hz, metadata, name, **cols)


def _pulse_train(times: tuple[float, ...], amplitude: float, width: float) -> TorqueInput:
    def torque(t: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.zeros_like(t)
        for t0 in times:
            out[(t >= t0) & (t < t0 + width)] += amplitude
        return out
    return torque


def impulse_trial(nominal: ParameterSet, controller: Controller, speed: float, *, controller_name: str = "sil",
                  perturbation: Perturbation | None = None, push_times_s: tuple[float, ...] = (1.0, 5.0, 9.0),
                  duration_s: float = 13.0, push_width_s: float = 0.1, peak_lean_rate: float = 0.5,
                  **kwargs: object) -> Recording:
    """An impulse trial: lateral pushes (lean-torque pulses) and the free responses after them.

    The pulse height is set so that each push alone gives a lean-rate step of about
    ``peak_lean_rate`` rad/s (impulse over the lean inertia ``M11``), alternating in sign.
    Other keyword arguments go to :func:`simulate`.
    """
    M11 = float(benchmark_matrices((perturbation or Perturbation()).true_plant(nominal)).M[..., 0, 0])
    amplitude = peak_lean_rate * M11 / push_width_s
    pos, neg = push_times_s[0::2], push_times_s[1::2]
    up, down = _pulse_train(pos, amplitude, push_width_s), _pulse_train(neg, -amplitude, push_width_s)
    meta = TrialMetadata(kind="impulse", controller=controller_name, speed_mps=speed, source="simulation")
    return simulate(nominal, controller, speed, duration_s, perturbation=perturbation,
                    lean_torque=lambda t: up(t) + down(t), metadata=meta, **kwargs)  # type: ignore[arg-type]


def sine_trial(nominal: ParameterSet, controller: Controller, speed: float, frequency_hz: float, *,
               controller_name: str = "sil", perturbation: Perturbation | None = None, amplitude: float = 1.0,
               settle_s: float = 3.0, periods: int = 10, **kwargs: object) -> Recording:
    """A sine trial: hand torque ``amplitude sin(2 pi f t)`` N m from t = 0.

    The recording lasts ``settle_s`` plus ``periods`` whole periods, so a window of the last
    ``periods`` periods is free of the start transient. Other keyword arguments go to :func:`simulate`.
    """
    duration = settle_s + periods / frequency_hz
    meta = TrialMetadata(kind="sine", controller=controller_name, speed_mps=speed, frequency_hz=frequency_hz,
                         source="simulation")
    return simulate(nominal, controller, speed, duration, perturbation=perturbation,
                    hand_torque=lambda t: amplitude * np.sin(2 * np.pi * frequency_hz * t), metadata=meta,
                    **kwargs)  # type: ignore[arg-type]
