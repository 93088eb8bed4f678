"""The bike's controllers as speed-scheduled gains: SIL, model matching, and gain tables.

Every controller computes the fork (steer) torque from the state and the external inputs:

    T_delta = F_total(v) x + G(v) [T_phi, T_hand]

with x = [phi, delta, phidot, deltadot] (rad, rad/s), T_phi the external lean torque and T_hand
the measured hand torque (N m). ``F_total`` has shape (n, 4) (N m/rad, N m s/rad) and ``G``
(n, 2) (dimensionless) for speeds of shape (n,) (m/s). The speed is the one the controller is
scheduled on: on the bike that is the *measured* speed.

- SIL only ("off", ``sil``): F_total = F_sil, G = [0, 1] (hand torque passed one to one).
- Model matching + SIL ("on", ``mm``): T_delta = F_mm x + g1 T_phi + g2 (T_hand + F_sil x), i.e.
  F_total = F_mm + g2 F_sil and G = [g1, g2], so that the plant behaves as reference + SIL.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from refbike.dynamics.matching import SolvedReference
from refbike.dynamics.parameters import ParameterSet
from refbike.dynamics.whipple import benchmark_matrices

__all__ = [
    "Controller",
    "SilController",
    "THESIS_SIL",
    "SilOnly",
    "ModelMatching",
    "matching_gains",
]


class Controller(Protocol):
    """Anything that schedules fork-torque gains on speed."""

    def gains(self, speeds: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(F_total (n, 4), G (n, 2))`` at ``speeds`` (m/s)."""
        ...


@dataclass(frozen=True)
class SilController:
    """The steer-into-lean stabiliser.

    ``T_delta = k_low (v_avg - v) phidot`` for ``v < v_avg`` and ``k_high (v - v_avg) phi`` above.

    Attributes
    ----------
    v_avg : float
        Switching speed, m/s.
    k_low : float
        Lean-rate gain below v_avg, N m s/rad per m/s.
    k_high : float
        Lean-angle gain above v_avg, N m/rad per m/s.
    """

    v_avg: float
    k_low: float
    k_high: float

    def __post_init__(self) -> None:
        for name in ("v_avg", "k_low", "k_high"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"sil.{name}: must be a finite non-negative number, got {value!r}")

    def feedback(self, speeds: ArrayLike) -> NDArray[np.float64]:
        """SIL feedback row per speed, shape (n, 4)."""
        v = np.asarray(speeds, dtype=float).reshape(-1)
        F = np.zeros((v.size, 4))
        low = v < self.v_avg
        F[low, 2] = self.k_low * (self.v_avg - v[low])
        F[~low, 0] = self.k_high * (v[~low] - self.v_avg)
        return F


#: the SIL controller the thesis bike's firmware runs (domain brief section 3): every default
#: SIL of the service, the bridge's simulated bike and the benches is this one
THESIS_SIL = SilController(v_avg=6.5, k_low=2.0, k_high=0.7)


@dataclass(frozen=True)
class SilOnly:
    """Model matching off: SIL only, hand torque passed one to one to the fork."""

    sil: SilController

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Speeds where the gains have a kink, m/s."""
        return (self.sil.v_avg,)

    def gains(self, speeds: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        F = self.sil.feedback(speeds)
        G = np.zeros((F.shape[0], 2))
        G[:, 1] = 1.0
        return F, G


def matching_gains(
    plant: ParameterSet | Mapping[str, Any], reference_values: Mapping[str, Any], speeds: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Model-matching gains from the steer row of ``M_c (A_r - A_c)`` and ``M_c M_r^-1``.

    Parameters
    ----------
    plant : ParameterSet or mapping
        The controlled bicycle (its nominal model: the one the gains are designed from).
    reference_values : mapping of str to float or ndarray (n,)
        The reference bicycle; arrays over ``speeds`` when it varies with speed.
    speeds : array_like, shape (n,)
        m/s.

    Returns
    -------
    F : ndarray, shape (n, 4)
        ``[f1, f2, f3, f4]`` on ``[phi, delta, phidot, deltadot]``.
    G : ndarray, shape (n, 2)
        ``[g1, g2]`` on ``[T_phi, T_delta_ref]``.
    """
    v = np.asarray(speeds, dtype=float).reshape(-1)
    mc = benchmark_matrices(plant)
    mr = benchmark_matrices(reference_values)
    Mr_inv = np.linalg.inv(mr.M)
    Mc = np.broadcast_to(mc.M, np.broadcast_shapes(mc.M.shape, Mr_inv.shape))
    # M_c A_lower = -M_c M^-1 [K(v), v C1]; the steer (second) row of the difference
    lower_r = -Mr_inv @ np.concatenate([mr.stiffness(v), mr.damping(v)], axis=-1)
    lower_c = -np.concatenate([mc.stiffness(v), mc.damping(v)], axis=-1)  # = M_c A_lower_c
    F = (Mc @ lower_r - lower_c)[..., 1, :]
    G = (Mc @ Mr_inv)[..., 1, :]
    return np.broadcast_to(F, (v.size, 4)).copy(), np.broadcast_to(G, (v.size, 2)).copy()


@dataclass(frozen=True)
class ModelMatching:
    """Model matching + SIL, designed from a nominal plant and a solved reference.

    Attributes
    ----------
    plant : ParameterSet
        The nominal model of the controlled bicycle the gains are designed from.
    reference : SolvedReference
    sil : SilController
    """

    plant: ParameterSet
    reference: SolvedReference
    sil: SilController

    @property
    def breakpoints(self) -> tuple[float, ...]:
        """Speeds where the gains have a kink, m/s."""
        return (self.sil.v_avg,)

    def matching(self, speeds: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Model-matching gains alone, ``(F_mm (n, 4), G (n, 2))``."""
        v = np.asarray(speeds, dtype=float).reshape(-1)
        return matching_gains(self.plant, self.reference.reference_values(v), v)

    def gains(self, speeds: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        F_mm, G = self.matching(speeds)
        return F_mm + G[:, 1:2] * self.sil.feedback(speeds), G
