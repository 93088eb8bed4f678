"""The linear bicycle with lateral tyre slip: the Whipple model with its two no-slip constraints
replaced by tyre forces with a first-order relaxation.

The Whipple model of :mod:`refbike.dynamics.whipple` assumes that neither wheel slips sideways;
the lateral contact forces are then whatever the constraints need. Here the rear-contact lateral
position ``y`` and the yaw angle ``psi`` are free coordinates beside lean ``phi`` and steer
``delta`` (axes of Meijaard et al. 2007: x forward, y right, z down), and each tyre pushes
sideways with

    (sigma / v) F' + F = C N alpha,

``sigma`` the relaxation length (m), ``C`` the cornering stiffness normalised by the normal load
``N`` (1/rad), ``alpha`` the slip angle (wheel heading minus direction of travel of the contact
point). With ``q = [y, psi, phi, delta]`` the linear equations are

    M4 q'' + v G q' + g K0 q = [F_R + F_F, w F_F, T_phi, T_delta - c cos(lam) F_F],

with ``M4`` the mass matrix of the four bodies in these coordinates, ``G`` the gyroscopic terms
of the spinning wheels and ``K0`` the benchmark's gravity stiffness (the potential energy does not
depend on ``y`` or ``psi``). Imposing the no-slip constraints ``y' = v psi`` and
``w psi' = (v delta + c delta') cos(lam)`` on these equations gives back the benchmark's M, C1,
K0 and K2 exactly (:func:`whipple_reduction`, tested), which checks ``M4`` and ``G``.

State ``x = [phi, delta, phidot, deltadot, v_y, psidot, F_R, F_F]``: the first four are the
Whipple states (so controllers and sensors read them unchanged), ``v_y = y' - v psi`` is the
rear contact's sideways speed in the frame's heading (m/s), ``F_R`` and ``F_F`` are the tyre
forces (N, positive to the right). Input ``u = [T_phi, T_delta]`` (N m).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from refbike.dynamics.parameters import ParameterSet
from refbike.dynamics.whipple import BenchmarkMatrices, benchmark_matrices

__all__ = ["LateralMatrices", "lateral_matrices", "whipple_reduction", "slip_state_space", "SLIP_STATES"]

#: names of the slip model's states, in order
SLIP_STATES: tuple[str, ...] = ("phi", "delta", "phidot", "deltadot", "v_y", "psidot", "F_R", "F_F")

# coordinate order of M4, G and K0
_Y, _PSI, _PHI, _DELTA = range(4)


@dataclass(frozen=True)
class LateralMatrices:
    """Coefficients of the unconstrained linear bicycle in ``q = [y, psi, phi, delta]``.

    Attributes
    ----------
    M4 : ndarray (4, 4)
        Mass matrix, kg, kg m, kg m^2.
    G : ndarray (4, 4)
        Gyroscopic matrix of the wheel spins, multiplied by v; kg m (skew-symmetric).
    K0 : ndarray (4, 4)
        Gravity stiffness, multiplied by g; kg m (only the phi, delta block is non-zero).
    g : float
        Gravitational acceleration, m/s^2.
    w, c, lam : float
        Wheelbase (m), trail (m), steer axis tilt (rad).
    N_R, N_F : float
        Static normal loads of the rear and front tyre, N.
    """

    M4: NDArray[np.float64]
    G: NDArray[np.float64]
    K0: NDArray[np.float64]
    g: float
    w: float
    c: float
    lam: float
    N_R: float
    N_F: float


def lateral_matrices(params: ParameterSet | Mapping[str, Any]) -> LateralMatrices:
    """Build ``M4``, ``G`` and ``K0`` of the unconstrained bicycle from the benchmark parameters.

    Each body's centre of mass moves sideways by ``y + psi x - phi z`` (rear frame and rear
    wheel) plus ``delta [cos(lam) (x - w - c) - sin(lam) z]`` (front frame and front wheel, which
    turn about the steer axis through ``(w + c, 0, 0)``); the bodies turn by ``(phi, 0, psi)``
    plus ``delta (sin(lam), 0, cos(lam))`` for the front. ``M4`` is the sum of ``m J'J`` and
    ``W' I W`` over the bodies. The wheels' spin angular momenta ``-(I_yy v / r)`` along their
    tilting axles give ``G``.

    Parameters
    ----------
    params : ParameterSet or mapping of name to float
        One bicycle (scalars).

    Returns
    -------
    LateralMatrices
    """
    p = params.values if isinstance(params, ParameterSet) else params
    f = {k: float(p[k]) for k in ("w", "c", "lam", "g", "rR", "mR", "IRxx", "IRyy", "xB", "zB", "mB", "IBxx",
                                   "IBxz", "IBzz", "xH", "zH", "mH", "IHxx", "IHxz", "IHzz", "rF", "mF", "IFxx", "IFyy")}
    w, c, lam, g = f["w"], f["c"], f["lam"], f["g"]
    sl, cl = np.sin(lam), np.cos(lam)

    def inertia(xx: float, xz: float, zz: float) -> NDArray[np.float64]:
        # the pitch moment of inertia never enters: no body pitches at first order
        return np.array([[xx, 0.0, xz], [0.0, 0.0, 0.0], [xz, 0.0, zz]])

    bodies = (  # mass, x, z, inertia about the centre of mass, turns with the steer
        (f["mR"], 0.0, -f["rR"], inertia(f["IRxx"], 0.0, f["IRxx"]), False),
        (f["mB"], f["xB"], f["zB"], inertia(f["IBxx"], f["IBxz"], f["IBzz"]), False),
        (f["mH"], f["xH"], f["zH"], inertia(f["IHxx"], f["IHxz"], f["IHzz"]), True),
        (f["mF"], w, -f["rF"], inertia(f["IFxx"], 0.0, f["IFxx"]), True),
    )
    M4 = np.zeros((4, 4))
    for m, x, z, I, front in bodies:  # noqa: E741 - I is the body's inertia tensor, as in the paper
        J = np.array([1.0, x, -z, (cl * (x - w - c) - sl * z) if front else 0.0])
        W = np.zeros((3, 4))
        W[2, _PSI] = 1.0
        W[0, _PHI] = 1.0
        if front:
            W[:, _DELTA] = (sl, 0.0, cl)
        M4 += m * np.outer(J, J) + W.T @ I @ W

    SR, SF = f["IRyy"] / f["rR"], f["IFyy"] / f["rF"]
    G = np.zeros((4, 4))
    G[_PHI, _PSI], G[_PSI, _PHI] = SR + SF, -(SR + SF)
    G[_PHI, _DELTA], G[_DELTA, _PHI] = SF * cl, -SF * cl
    G[_DELTA, _PSI], G[_PSI, _DELTA] = SF * sl, -SF * sl

    bench = benchmark_matrices(p)
    K0 = np.zeros((4, 4))
    K0[2:, 2:] = bench.K0
    mT = f["mR"] + f["mB"] + f["mH"] + f["mF"]
    xT = (f["xB"] * f["mB"] + f["xH"] * f["mH"] + w * f["mF"]) / mT
    return LateralMatrices(M4=M4, G=G, K0=K0, g=g, w=w, c=c, lam=lam,
                           N_R=g * mT * (w - xT) / w, N_F=g * mT * xT / w)


def whipple_reduction(lat: LateralMatrices) -> BenchmarkMatrices:
    """Impose the no-slip constraints on the unconstrained equations: the benchmark's matrices.

    With ``psi' = mu delta' + (cos(lam) / w) v delta`` (``mu = c cos(lam) / w``) and
    ``y' = v psi``, Kane's projection ``T' (M4 q'' + v G q' + g K0 q)`` with ``T`` the partial
    velocities of ``[phidot, deltadot]`` gives ``M = T' M4 T``, ``C1 = T' (M4 A1 + G T)`` and
    ``K2 = T' (M4 A2 + G B)``. Used to check :func:`lateral_matrices` against Meijaard et al.
    """
    cl = np.cos(lat.lam)
    mu = lat.c * cl / lat.w
    T = np.zeros((4, 2))
    T[_PSI, 1], T[_PHI, 0], T[_DELTA, 1] = mu, 1.0, 1.0
    A1 = np.zeros((4, 2))  # q'' terms in v * [phidot, deltadot]
    A1[_Y, 1], A1[_PSI, 1] = mu, cl / lat.w
    A2 = np.zeros((4, 2))  # q'' terms in v^2 * [phi, delta]
    A2[_Y, 1] = cl / lat.w
    Bv = np.zeros((4, 2))  # q' terms in v * [phi, delta] (psi' only: G ignores y')
    Bv[_PSI, 1] = cl / lat.w
    M = T.T @ lat.M4 @ T
    C1 = T.T @ (lat.M4 @ A1 + lat.G @ T)
    K2 = T.T @ (lat.M4 @ A2 + lat.G @ Bv)
    return BenchmarkMatrices(M=M, C1=C1, K0=lat.K0[2:, 2:].copy(), K2=K2, g=lat.g)


def slip_state_space(params: ParameterSet | Mapping[str, Any] | LateralMatrices, speed: float,
                     relaxation_length: float, cornering_stiffness: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """State and input matrices of the bicycle with tyre slip at one speed.

    Parameters
    ----------
    params : ParameterSet, mapping or LateralMatrices
        The bicycle.
    speed : float
        Forward speed, m/s (> 0).
    relaxation_length : float
        Tyre relaxation length sigma, m (> 0), the same for both tyres.
    cornering_stiffness : float
        Cornering stiffness per unit normal load C, 1/rad (> 0), the same for both tyres.

    Returns
    -------
    A : ndarray (8, 8)
    B : ndarray (8, 2)
        For ``x`` and ``u`` as in the module docstring.
    """
    if not speed > 0:
        raise ValueError(f"speed: tyre slip needs a forward speed > 0 m/s, got {speed!r}")
    if not relaxation_length > 0:
        raise ValueError(f"relaxation_length: must be > 0 m, got {relaxation_length!r}")
    if not cornering_stiffness > 0:
        raise ValueError(f"cornering_stiffness: must be > 0 1/rad, got {cornering_stiffness!r}")
    lat = params if isinstance(params, LateralMatrices) else lateral_matrices(params)
    v, sig, C = float(speed), float(relaxation_length), float(cornering_stiffness)
    w, c, cl = lat.w, lat.c, np.cos(lat.lam)
    # velocities nu = [v_y, psidot, phidot, deltadot] in q order; y'' = v_y' + v psidot
    D = v * lat.G
    D[:, _PSI] += v * lat.M4[:, _Y]
    Minv = np.linalg.inv(lat.M4)
    S_tyre = np.array([[1.0, 1.0], [0.0, w], [0.0, 0.0], [0.0, -c * cl]])  # generalised forces of F_R, F_F
    nu = [4, 5, 2, 3]  # where nu sits in x
    A = np.zeros((8, 8))
    B = np.zeros((8, 2))
    A[0, 2] = A[1, 3] = 1.0
    A[np.ix_(nu, nu)] = -Minv @ D
    A[np.ix_(nu, [0, 1])] = -lat.g * Minv @ lat.K0[:, 2:]
    A[np.ix_(nu, [6, 7])] = Minv @ S_tyre
    B[nu, :] = Minv[:, 2:]
    # slip angles: alpha_R = -v_y / v, alpha_F = delta cos(lam) - (v_y + w psidot - c cos(lam) deltadot) / v
    kR, kF = C * lat.N_R / sig, C * lat.N_F / sig
    A[6, 4], A[6, 6] = -kR, -v / sig
    A[7, 1], A[7, 3], A[7, 4], A[7, 5], A[7, 7] = kF * v * cl, kF * c * cl, -kF, -kF * w, -v / sig
    return A, B

