"""The sampled loops of many conditions at once: one stack of matrices, one call per numpy step.

A prediction evaluates the sampled loop of :mod:`refbike.diagnosis.discrete` at every condition
of an experiment (each controller, speed and, with Coulomb friction, steer-rate amplitude), and a
fit evaluates predictions hundreds of times. The loops are small (5-10 states), so built one by
one their cost is the interpreter's, not the arithmetic's. :func:`sampled_loops` builds the same
loops for a list of conditions of one controller as stacked arrays (the same equations as
:func:`~refbike.diagnosis.discrete.sampled_loop`, to rounding); :func:`stacked_weaves` and
:func:`stacked_bode` are :func:`~refbike.diagnosis.discrete.discrete_weave` and
:func:`~refbike.diagnosis.discrete.discrete_bode` over the stack.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from refbike.dynamics.controllers import Controller
from refbike.dynamics.parameters import ParameterSet

from .discrete import FORK_RATE_SOURCES, _expm
from .effects import MOTOR_SCOPES
from .perturbation import Perturbation, plant_state_spaces

__all__ = ["StackedLoops", "sampled_loops", "stacked_weaves", "stacked_bode"]


@dataclass(frozen=True)
class StackedLoops:
    """``k`` sampled loops of one controller: ``z+ = M[i] z + N[i] h``, ``y = C z``.

    Attributes
    ----------
    M : ndarray (k, n, n)
    N : ndarray (k, n)
    C : ndarray (2, n)
        Measured lean rate (rad/s) and fork angle (rad); the same for every condition.
    T : float
        Sample period, s.
    """

    M: NDArray[np.float64]
    N: NDArray[np.float64]
    C: NDArray[np.float64]
    T: float


#: memo of stacked plant discretisations (a fit varies the controller side more often than the plant)
_ZOH: dict[tuple[bytes, bytes, float, float], tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]] = {}


def _zoh_stack(A: NDArray[np.float64], b: NDArray[np.float64], T: float, f: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Per condition ``Phi = e^{AT}`` and the input integrals of the late (first f T) and on-time parts."""
    key = (A.tobytes(), b.tobytes(), float(T), float(f))
    hit = _ZOH.get(key)
    if hit is None:
        k, n = b.shape
        aug = np.zeros((k, n + 1, n + 1))
        aug[:, :n, :n] = A
        aug[:, :n, n] = b
        E_full = _expm(aug * T)
        if f <= 0:
            hit = (E_full[:, :n, :n], np.zeros((k, n)), E_full[:, :n, n])
        else:
            E_late = _expm(aug * (f * T))
            E_rest = _expm(aug * ((1 - f) * T))
            hit = (E_full[:, :n, :n], (E_rest[:, :n, :n] @ E_late[:, :n, n:])[..., 0], E_rest[:, :n, n])
        if len(_ZOH) > 2048:
            _ZOH.clear()
        _ZOH[key] = hit
    return hit


def sampled_loops(nominal: ParameterSet, controller: Controller, speeds: Sequence[float], perturbation: Perturbation,
                  *, extra_viscous: Sequence[float] | None = None, motor_scope: str = "all", rate_hz: float = 100.0,
                  fork_rate: str = "exact") -> StackedLoops:
    """:func:`~refbike.diagnosis.discrete.sampled_loop` at each of ``speeds`` (true, m/s), with
    ``extra_viscous`` (N m s/rad, one per speed; default 0) added steer damping."""
    if motor_scope not in MOTOR_SCOPES:
        raise ValueError(f"motor_scope: must be one of {MOTOR_SCOPES}, got {motor_scope!r}")
    if fork_rate not in FORK_RATE_SOURCES:
        raise ValueError(f"fork_rate: must be one of {FORK_RATE_SOURCES}, got {fork_rate!r}")
    p = perturbation
    T = 1.0 / rate_hz
    v = np.asarray(speeds, dtype=float).reshape(-1)
    k = v.size
    A, B = plant_state_spaces(nominal, p, v)
    nx = A.shape[1]
    b = B[:, :, 1].copy()
    ev = np.zeros(k) if extra_viscous is None else np.asarray(extra_viscous, dtype=float)
    A[:, :, 3] -= b * ev[:, None]
    d, f = divmod(p.delay / T, 1.0)
    d = int(d)
    if f > 1 - 1e-9:
        d, f = d + 1, 0.0
    Phi, late, on_time = _zoh_stack(A, b, T, f)

    v_m = p.measured_speed(v)
    F, G = controller.gains(v_m)
    F, g = F * p.sensor_scale, G[:, 1]
    gain = p.motor_gain
    if motor_scope == "all":
        K, gk = gain * F, gain * g
    else:
        sil = getattr(controller, "sil", None)
        F_sil = sil.feedback(v_m) * p.sensor_scale if sil is not None else np.zeros((k, 4))
        K, gk = gain * (F - F_sil) + F_sil, gain * g

    slots = d + 1
    backward = fork_rate == "backward_difference"
    n = nx + slots + int(backward)
    row = np.zeros((k, n))  # applied torque u_k as a function of the loop state
    row[:, :4] = K
    if backward:  # deltadot_k = (delta_k - delta_{k-1}) / T
        row[:, 1] += K[:, 3] / T
        row[:, 3] = 0.0
        row[:, n - 1] = -K[:, 3] / T
    M = np.zeros((k, n, n))
    N = np.zeros((k, n))
    M[:, :nx, :nx] = Phi
    M[:, :nx, nx + d] += late
    if d == 0:
        M[:, :nx, :] += on_time[:, :, None] * row[:, None, :]
        N[:, :nx] += on_time * gk[:, None]
    else:
        M[:, :nx, nx + d - 1] += on_time
    M[:, nx, :] += row
    N[:, nx] = gk
    for i in range(1, slots):
        M[:, nx + i, nx + i - 1] = 1.0
    if backward:
        M[:, n - 1, 1] = 1.0
    C = np.zeros((2, n))
    C[0, 2] = p.gyro_scale
    C[1, 1] = p.fork_scale
    return StackedLoops(M, N, C, T)


def stacked_weaves(loops: StackedLoops, which: Sequence[int], near: Sequence[complex]) -> NDArray[np.complex128]:
    """Per loop ``which[j]``, the s-plane eigenvalue nearest ``near[j]`` (upper half plane), 1/s."""
    mu = np.linalg.eigvals(loops.M[np.asarray(which, dtype=int)]).astype(complex)
    # per row as discrete_weave: the nonzero eigenvalues, those in the upper half plane if any,
    # the one nearest the seed (all rows at once: candidates masked, first of equals kept)
    valid = np.abs(mu) > 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.log(np.where(valid, mu, 1.0)) / loops.T
    upper = valid & (s.imag > 0)
    candidate = np.where(np.any(upper, axis=1, keepdims=True), upper, valid)
    distance = np.where(candidate, np.abs(s - np.asarray(near, dtype=complex)[:, None]), np.inf)
    return s[np.arange(s.shape[0]), np.argmin(distance, axis=1)]


def stacked_bode(loops: StackedLoops, which: Sequence[int], frequencies_hz: Sequence[float]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gain (dB) and phase (deg) from hand torque to lean rate and fork angle of loop ``which[j]``
    at ``frequencies_hz[j]``; each shape (2, m)."""
    idx = np.asarray(which, dtype=int)
    z = np.exp(2j * np.pi * np.asarray(frequencies_hz, dtype=float) * loops.T)
    n = loops.M.shape[1]
    X = np.linalg.solve(z[:, None, None] * np.eye(n) - loops.M[idx], loops.N[idx][..., None])
    H = loops.C @ X[..., 0].T
    with np.errstate(divide="ignore"):
        gain = 20 * np.log10(np.abs(H))
    return gain, np.degrees(np.angle(H))
