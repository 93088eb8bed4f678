"""The bike's loop as it really runs: 100 Hz sampling, zero-order hold, delay, sensor and motor errors.

Predictions for the diagnosis come from this exact discrete-time model rather than from the
continuous closed loop, because the hold alone moves the weave by about 0.2 1/s and 1-3 % in
frequency at the speeds of the trials. With ``x = [phi, delta, phidot, deltadot]`` and sample
period T the firmware computes at ``t_k``

    u_k = F(v_m) S x_k + G(v_m) [0, h_k]      (h = measured hand torque, S = sensor scales)

and the motor applies ``k u`` from ``t_k + tau`` to ``t_{k+1} + tau``. A delay ``tau = (d + f) T``
(``0 <= f < 1``) splits each sample interval into a part driven by ``u_{k-d-1}`` and one by
``u_{k-d}``; the loop state is ``[x_k, u_{k-1}, ..., u_{k-d-1}]``, plus the previous fork angle
when the controller's fork rate is a backward difference (as on the bike). With tyre slip ``x``
has eight states (:mod:`refbike.dynamics.tyres`); the controller reads its first four. Viscous friction (and the
describing-function equivalent of Coulomb friction, ``4 tau / (pi * amplitude)``) acts on the
continuous plant. Eigenvalues are mapped back to the s-plane by ``log(mu) / T``; frequency
responses are the discrete transfer functions at ``exp(j w T)``, i.e. what a sampled sine fit of
sampled signals measures.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import lfilter, ss2tf

from refbike.dynamics.controllers import Controller
from refbike.dynamics.parameters import ParameterSet

from .effects import MOTOR_SCOPES
from .perturbation import Perturbation, plant_state_space

__all__ = ["MOTOR_SCOPES", "FORK_RATE_SOURCES", "SampledLoop", "sampled_loop", "discrete_weave", "discrete_bode", "impulse_response",
           "free_response", "forced_response", "observed_start", "lean_rate_rows"]


def _expm(M: NDArray[np.float64]) -> NDArray[np.float64]:
    """Matrix exponential of a small matrix, or of each of a stack of them (last two axes).

    scipy's ``expm`` costs milliseconds per call on 5x5 matrices; the loop matrices here have
    ``|A T|`` near 1, where 18 Taylor terms after scaling to norm 1/2 are exact to rounding. A stack
    takes the scaling of its largest matrix (``discrete_stack`` discretises all conditions at once).
    """
    norm = float(np.max(np.sum(np.abs(M), axis=-2)))
    s = max(0, int(np.ceil(np.log2(norm))) + 1) if norm > 0.5 else 0
    X = M / (2.0**s)
    term = np.broadcast_to(np.eye(M.shape[-1]), M.shape).copy()
    out = term.copy()
    for k in range(1, 18):
        term = term @ X / k
        out += term
    for _ in range(s):
        out = out @ out
    return out


#: memo of plant discretisations: a fit varies the controller side (gains, sensor scales, motor
#: factor) far more often than the plant, whose discretisation is the loop's main cost
_ZOH: dict[tuple[bytes, bytes, float, float], tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]] = {}


def _zoh_integrals(A: NDArray[np.float64], b: NDArray[np.float64], T: float, f: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``Phi = e^{AT}``, and the input integrals of the late (first f T) and on-time parts (memoised)."""
    key = (A.tobytes(), b.tobytes(), float(T), float(f))
    hit = _ZOH.get(key)
    if hit is None:
        if len(_ZOH) > 8192:
            _ZOH.clear()
        hit = _ZOH[key] = _zoh_compute(A, b, T, f)
    return hit[0].copy(), hit[1].copy(), hit[2].copy()


def _zoh_compute(A: NDArray[np.float64], b: NDArray[np.float64], T: float, f: float) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    n = A.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n] = A
    aug[:n, n] = b
    E_full = _expm(aug * T)
    Phi = E_full[:n, :n]
    if f <= 0:
        return Phi, np.zeros(n), E_full[:n, n]
    E_late = _expm(aug * (f * T))  # input applied during [0, fT): the previous command
    E_rest = _expm(aug * ((1 - f) * T))
    late = E_rest[:n, :n] @ E_late[:n, n]
    return Phi, late, E_rest[:n, n]


@dataclass(frozen=True)
class SampledLoop:
    """One closed loop at one speed in discrete time: ``z+ = M z + N h``, ``y = C z``.

    Attributes
    ----------
    M : ndarray (n, n)
    N : ndarray (n,)
        From the measured hand torque, N m.
    C : ndarray (2, n)
        Measured lean rate (rad/s) and fork angle (rad).
    T : float
        Sample period, s.
    lean_kick : ndarray (n,)
        State jump of a unit lean-torque impulse (N m s), for impulse responses.
    n_plant : int
        Number of plant states at the front of the loop state (4, or 8 with tyre slip); the
        delay line's command slots follow them.
    """

    M: NDArray[np.float64]
    N: NDArray[np.float64]
    C: NDArray[np.float64]
    T: float
    lean_kick: NDArray[np.float64]
    n_plant: int = 4


#: where the controller's fork rate comes from: the true rate, or the backward difference of the
#: measured fork angle (the thesis firmware: "first-order numerical differentiation")
FORK_RATE_SOURCES: tuple[str, ...] = ("backward_difference", "exact")


def sampled_loop(nominal: ParameterSet, controller: Controller, speed: float, perturbation: Perturbation,
                 *, extra_viscous: float = 0.0, motor_scope: str = "all", rate_hz: float = 100.0,
                 fork_rate: str = "exact") -> SampledLoop:
    """Build the sampled loop of ``controller`` (designed from ``nominal``) on the true bicycle.

    Parameters
    ----------
    nominal : ParameterSet
    controller : Controller
    speed : float
        True speed, m/s.
    perturbation : Perturbation
    extra_viscous : float
        Added steer damping, N m s/rad (e.g. a Coulomb friction's describing-function equivalent).
    motor_scope : {"all", "except_sil"}
        What the motor torque factor scales.
    rate_hz : float
        Loop rate, Hz.
    fork_rate : {"exact", "backward_difference"}
        The controller's fork rate. With ``"backward_difference"`` the loop state ends with the
        previous sample's (true) fork angle.
    """
    if motor_scope not in MOTOR_SCOPES:
        raise ValueError(f"motor_scope: must be one of {MOTOR_SCOPES}, got {motor_scope!r}")
    if fork_rate not in FORK_RATE_SOURCES:
        raise ValueError(f"fork_rate: must be one of {FORK_RATE_SOURCES}, got {fork_rate!r}")
    p = perturbation
    T = 1.0 / rate_hz
    A, B = plant_state_space(nominal, p, speed)
    nx = A.shape[0]
    b = B[:, 1].copy()
    A[:, 3] -= b * extra_viscous
    d, f = divmod(p.delay / T, 1.0)
    d = int(d)
    if f > 1 - 1e-9:
        d, f = d + 1, 0.0
    Phi, late, on_time = _zoh_integrals(A, b, T, f)

    v_m = np.array([float(p.measured_speed(speed))])
    F, G = controller.gains(v_m)
    F, g = F[0] * p.sensor_scale, G[0, 1]
    k = p.motor_gain
    if motor_scope == "all":
        K, gk, K_fixed = k * F, k * g, np.zeros(4)
    else:
        sil = getattr(controller, "sil", None)
        F_sil = sil.feedback(v_m)[0] * p.sensor_scale if sil is not None else np.zeros(4)
        K, gk, K_fixed = k * (F - F_sil), k * g, F_sil
    K = K + K_fixed  # applied torque per true Whipple state

    # loop state z = [x, u_{k-1}, ..., u_{k-d-1}(, delta_{k-1})] (u = applied torque, d+1 slots)
    slots = d + 1
    backward = fork_rate == "backward_difference"
    n = nx + slots + int(backward)
    row = np.zeros(n)  # applied torque u_k as a function of the loop state
    row[:4] = K
    if backward:  # deltadot_k = (delta_k - delta_{k-1}) / T
        row[1] += K[3] / T
        row[3] = 0.0
        row[n - 1] = -K[3] / T
    M = np.zeros((n, n))
    N = np.zeros(n)
    # x+ = Phi x + late u_{k-d-1} + on_time u_{k-d}
    M[:nx, :nx] = Phi
    M[:nx, nx + d] += late  # u_{k-d-1} is slot d (0-based: slot i holds u_{k-1-i})
    if d == 0:
        M[:nx, :] += np.outer(on_time, row)
        N[:nx] += on_time * gk
    else:
        M[:nx, nx + d - 1] += on_time
    # shift register: new slot 0 = u_k, slot i = old slot i-1
    M[nx, :] += row
    N[nx] = gk
    for i in range(1, slots):
        M[nx + i, nx + i - 1] = 1.0
    if backward:
        M[n - 1, 1] = 1.0
    C = np.zeros((2, n))
    C[0, 2] = p.gyro_scale
    C[1, 1] = p.fork_scale
    kick = np.zeros(n)
    kick[:nx] = B[:, 0]
    return SampledLoop(M, N, C, T, kick, nx)


def discrete_weave(loop: SampledLoop, near: complex) -> complex:
    """The s-plane eigenvalue of the sampled loop nearest ``near`` (upper half plane), 1/s."""
    mu = np.linalg.eigvals(loop.M)
    mu = mu[np.abs(mu) > 1e-12]
    s = np.log(mu.astype(complex)) / loop.T
    s = s[s.imag > 0] if np.any(s.imag > 0) else s
    return complex(s[np.argmin(np.abs(s - near))])


def discrete_bode(loop: SampledLoop, frequencies_hz: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gain (dB) from measured hand torque to measured lean rate and fork angle, shape (2, m)."""
    f = np.asarray(frequencies_hz, dtype=float).reshape(-1)
    z = np.exp(2j * np.pi * f * loop.T)
    n = loop.M.shape[0]
    # one stacked solve for every frequency (the same LAPACK solve per matrix as one at a time)
    X = np.linalg.solve(z[:, None, None] * np.eye(n) - loop.M, np.broadcast_to(loop.N[:, None], (f.size, n, 1)))
    H = loop.C @ X[..., 0].T
    with np.errstate(divide="ignore"):
        gain = 20 * np.log10(np.abs(H))
    return gain, np.degrees(np.angle(H))


def impulse_response(loop: SampledLoop, n_samples: int) -> NDArray[np.float64]:
    """Measured lean rate after a unit lean-torque impulse at t = 0, shape (n_samples,)."""
    z = np.zeros(loop.M.shape[0])
    z[:loop.n_plant] = loop.lean_kick[:loop.n_plant]
    return free_response(loop, z, n_samples)


def lean_rate_rows(loop: SampledLoop, n_samples: int) -> NDArray[np.float64]:
    """The measured lean rate ``k`` samples after any start state, as rows ``C[0] M^k``,
    shape (n_samples, n): many free responses of one loop are then one product each
    (``free_response`` and ``observed_start`` take them as ``rows``)."""
    rows = np.empty((n_samples, loop.M.shape[0]))
    r = np.array(loop.C[0], dtype=float)
    for k in range(n_samples):
        rows[k] = r
        r = r @ loop.M
    return rows


def free_response(loop: SampledLoop, z0: NDArray[np.float64], n_samples: int,
                  rows: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """Measured lean rate of the unforced loop from loop state ``z0``, shape (n_samples,)
    (``rows``: the loop's :func:`lean_rate_rows` of at least ``n_samples``, to reuse them)."""
    if rows is not None:
        return rows[:n_samples] @ np.asarray(z0, dtype=float)
    z = np.array(z0, dtype=float)
    out = np.empty(n_samples)
    for k in range(n_samples):
        out[k] = loop.C[0] @ z
        z = loop.M @ z
    return out


def observed_start(loop: SampledLoop, z_logged: NDArray[np.float64], unknown: Sequence[int],
                   lean_rate: NDArray[np.float64], rows: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """The loop state at a window's start, with the states the log lacks fitted to the window.

    With tyre slip the log holds neither the tyre states (sideways speed, yaw rate, forces) nor,
    exactly, the fork rate (a backward difference while fast tyre modes ring). Those components
    of the start state are chosen so that the loop's free response best reproduces the window's
    measured lean rate (linear least squares, a smoother of the window); the logged components
    stay as logged. The model's own eigenvalues are untouched: the start state only sets how
    much of each mode the window holds, which is what biases the weave estimator.

    Parameters
    ----------
    loop : SampledLoop
    z_logged : ndarray (n,)
        The loop state as logged (unknown components: any value, e.g. 0).
    unknown : sequence of int
        Indices of the components to fit.
    lean_rate : ndarray (m,)
        Measured lean rate over the window, rad/s (fewer than ``2 len(unknown)`` samples: no fit).
    rows : ndarray (>= m, n), optional
        The loop's :func:`lean_rate_rows`, when several windows share the loop.

    Returns
    -------
    ndarray (n,)
    """
    z = np.array(z_logged, dtype=float)
    idx = list(unknown)
    y = np.asarray(lean_rate, dtype=float)
    if not idx or y.size < 2 * len(idx):
        return z
    Z0 = np.zeros((z.size, len(idx) + 1))
    Z0[:, 0] = z
    Z0[idx, np.arange(1, len(idx) + 1)] = 1.0
    if rows is not None:
        resp = rows[:y.size] @ Z0
    else:
        resp = np.empty((y.size, len(idx) + 1))
        for k in range(y.size):
            resp[k] = loop.C[0] @ Z0
            Z0 = loop.M @ Z0
    b, *_ = np.linalg.lstsq(resp[:, 1:], y - resp[:, 0], rcond=None)
    z[idx] += b
    return z


def forced_response(loop: SampledLoop, hand_torques: Sequence[NDArray[np.float64]]) -> list[NDArray[np.float64]]:
    """Measured lean rate and fork angle of the loop driven from rest by hand-torque records.

    Parameters
    ----------
    loop : SampledLoop
    hand_torques : sequence of ndarray (m_i,)
        Measured hand torque per sample, N m, one record per trial (the loop's transfer
        functions are built once for all of them).

    Returns
    -------
    list of ndarray (2, m_i)
        Lean rate (rad/s) and fork angle (rad) at each sample of each record.
    """
    # the loop is linear: push each record through its two transfer functions at C speed (one
    # ss2tf for both outputs: the same numerators, row by row, over one shared denominator)
    num, den = ss2tf(loop.M, loop.N[:, None], loop.C, np.zeros((2, 1)))
    out = []
    for u in hand_torques:
        u = np.asarray(u, dtype=float)
        out.append(np.stack([lfilter(num[row], den, u) for row in range(2)]))
    return out
