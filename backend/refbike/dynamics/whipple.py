"""The linearised Carvallo-Whipple bicycle of Meijaard et al. (2007), vectorised.

    M q'' + v C1 q' + (g K0 + v^2 K2) q = f,    q = [phi, delta],  f = [T_phi, T_delta]

State x = [phi, delta, phidot, deltadot] (rad, rad/s), input u = [T_phi, T_delta] (N m).
Every function accepts parameter values that are floats or numpy arrays (broadcast together), so
the same code evaluates one bicycle, a speed sweep, or thousands of uncertainty samples at once.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from refbike.dynamics.parameters import ParameterSet

__all__ = ["BenchmarkMatrices", "benchmark_matrices", "state_space", "lean_row"]


@dataclass(frozen=True)
class BenchmarkMatrices:
    """The benchmark coefficient matrices of one (or a batch of) bicycle(s).

    Attributes
    ----------
    M : ndarray, shape (..., 2, 2)
        Mass matrix, kg m^2 (and kg m).
    C1 : ndarray, shape (..., 2, 2)
        Velocity-damping coefficients, multiplied by v; kg m^2 (and kg m).
    K0 : ndarray, shape (..., 2, 2)
        Gravity stiffness coefficients, multiplied by g; kg m.
    K2 : ndarray, shape (..., 2, 2)
        Velocity stiffness coefficients, multiplied by v^2; kg (and kg m).
    g : float or ndarray
        Gravitational acceleration, m/s^2.
    """

    M: NDArray[np.float64]
    C1: NDArray[np.float64]
    K0: NDArray[np.float64]
    K2: NDArray[np.float64]
    g: Any

    def stiffness(self, v: ArrayLike) -> NDArray[np.float64]:
        """``g K0 + v^2 K2`` for speeds ``v`` (m/s); shape broadcast(batch, v) + (2, 2)."""
        v = np.asarray(v)[..., None, None]
        return np.asarray(self.g)[..., None, None] * self.K0 + v**2 * self.K2

    def damping(self, v: ArrayLike) -> NDArray[np.float64]:
        """``v C1`` for speeds ``v`` (m/s)."""
        v = np.asarray(v)[..., None, None]
        return v * self.C1


def _mat(a: Any, b: Any, c: Any, d: Any) -> NDArray[np.float64]:
    # no dtype coercion: complex inputs (complex-step derivatives) must stay complex
    a, b, c, d = np.broadcast_arrays(*(np.asarray(x) * 1.0 for x in (a, b, c, d)))
    return np.stack([np.stack([a, b], -1), np.stack([c, d], -1)], -2)


def benchmark_matrices(params: ParameterSet | Mapping[str, Any]) -> BenchmarkMatrices:
    """Compute M, C1, K0 and K2 from the benchmark parameters (Meijaard et al. 2007, appendix A).

    Parameters
    ----------
    params : ParameterSet or mapping of name to float or array
        The 24 parameters that enter the linear model (IByy and IHyy are not needed). Arrays
        broadcast, giving a batch of bicycles.

    Returns
    -------
    BenchmarkMatrices
    """
    p = params.values if isinstance(params, ParameterSet) else params
    w, c, lam, g = p["w"], p["c"], p["lam"], p["g"]
    rR, mR, IRxx, IRyy = p["rR"], p["mR"], p["IRxx"], p["IRyy"]
    xB, zB, mB, IBxx, IBxz, IBzz = p["xB"], p["zB"], p["mB"], p["IBxx"], p["IBxz"], p["IBzz"]
    xH, zH, mH, IHxx, IHxz, IHzz = p["xH"], p["zH"], p["mH"], p["IHxx"], p["IHxz"], p["IHzz"]
    rF, mF, IFxx, IFyy = p["rF"], p["mF"], p["IFxx"], p["IFyy"]
    sl, cl = np.sin(lam), np.cos(lam)

    # whole bicycle
    mT = mR + mB + mH + mF
    xT = (xB * mB + xH * mH + w * mF) / mT
    zT = (-rR * mR + zB * mB + zH * mH - rF * mF) / mT
    ITxx = IRxx + IBxx + IHxx + IFxx + mR * rR**2 + mB * zB**2 + mH * zH**2 + mF * rF**2
    ITxz = IBxz + IHxz - mB * xB * zB - mH * xH * zH + mF * w * rF
    IRzz, IFzz = IRxx, IFxx
    ITzz = IRzz + IBzz + IHzz + IFzz + mB * xB**2 + mH * xH**2 + mF * w**2
    # front assembly (fork + handlebar + front wheel)
    mA = mH + mF
    xA = (xH * mH + w * mF) / mA
    zA = (zH * mH - rF * mF) / mA
    IAxx = IHxx + IFxx + mH * (zH - zA) ** 2 + mF * (rF + zA) ** 2
    IAxz = IHxz - mH * (xH - xA) * (zH - zA) + mF * (w - xA) * (rF + zA)
    IAzz = IHzz + IFzz + mH * (xH - xA) ** 2 + mF * (w - xA) ** 2
    uA = (xA - w - c) * cl - zA * sl
    IAll = mA * uA**2 + IAxx * sl**2 + 2 * IAxz * sl * cl + IAzz * cl**2
    IAlx = -mA * uA * zA + IAxx * sl + IAxz * cl
    IAlz = mA * uA * xA + IAxz * sl + IAzz * cl
    mu = c * cl / w
    SR, SF = IRyy / rR, IFyy / rF
    ST = SR + SF
    SA = mA * uA + mu * mT * xT

    M = _mat(ITxx, IAlx + mu * ITxz, IAlx + mu * ITxz, IAll + 2 * mu * IAlz + mu**2 * ITzz)
    K0 = _mat(mT * zT, -SA, -SA, -SA * sl)
    zero = np.zeros_like(np.asarray(mT) * 1.0)
    K2 = _mat(zero, (ST - mT * zT) / w * cl, zero, (SA + SF * sl) / w * cl)
    C1 = _mat(
        zero,
        mu * ST + SF * cl + ITxz / w * cl - mu * mT * zT,
        -(mu * ST + SF * cl),
        IAlz / w * cl + mu * (SA + ITzz / w * cl),
    )
    return BenchmarkMatrices(M=M, C1=C1, K0=K0, K2=K2, g=g)


def state_space(
    params: ParameterSet | Mapping[str, Any] | BenchmarkMatrices, speeds: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """State and input matrices of the open-loop bicycle at each speed.

    Parameters
    ----------
    params : ParameterSet, mapping or BenchmarkMatrices
        The bicycle (a batch if its values are arrays).
    speeds : array_like
        Forward speeds, m/s.

    Returns
    -------
    A : ndarray, shape broadcast(batch, speeds) + (4, 4)
    B : ndarray, shape batch + (4, 2)
        Input matrix for u = [T_phi, T_delta] (independent of speed).
    """
    mats = params if isinstance(params, BenchmarkMatrices) else benchmark_matrices(params)
    Minv = np.linalg.inv(mats.M)
    lower_K = -Minv @ mats.stiffness(speeds)
    lower_C = -Minv @ mats.damping(speeds)
    shape = np.broadcast_shapes(lower_K.shape, lower_C.shape)
    A = np.zeros(shape[:-2] + (4, 4))
    A[..., 0, 2] = 1.0
    A[..., 1, 3] = 1.0
    A[..., 2:, :2] = lower_K
    A[..., 2:, 2:] = lower_C
    B = np.zeros(Minv.shape[:-2] + (4, 2))
    B[..., 2:, :] = Minv
    return A, B


def lean_row(mats: BenchmarkMatrices) -> dict[str, NDArray[np.float64]]:
    """The six lean-row entries that model matching with steer torque alone must preserve.

    Returns
    -------
    dict
        ``M11``, ``M12``, ``C1_12``, ``K0_11``, ``K0_12``, ``K2_12`` (``C1_11`` and ``K2_11`` are
        identically zero in the benchmark model).
    """
    return {
        "M11": mats.M[..., 0, 0],
        "M12": mats.M[..., 0, 1],
        "C1_12": mats.C1[..., 0, 1],
        "K0_11": mats.K0[..., 0, 0],
        "K0_12": mats.K0[..., 0, 1],
        "K2_12": mats.K2[..., 0, 1],
    }
