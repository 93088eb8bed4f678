"""Gain tables the firmware interpolates linearly in measured speed.

The grid is chosen adaptively: starting from a coarse uniform grid, an interval is halved while
the closed-loop weave eigenvalue obtained with the linearly interpolated table differs from the
one with the exact gains by more than the tolerance anywhere inside it. The achieved bound is
measured on a check grid that is independent of (and much finer than) the table grid.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from refbike.dynamics.closed_loop import ClosedLoop
from refbike.dynamics.controllers import Controller
from refbike.dynamics.modes import eigen_sweep
from refbike.dynamics.parameters import ParameterSet

__all__ = ["GainSchedule", "TableController", "build_gain_table", "weave_interpolation_error"]


@dataclass(frozen=True)
class GainSchedule:
    """A speed-scheduled gain table.

    Attributes
    ----------
    speeds : ndarray, shape (n,)
        Increasing grid, m/s.
    F_total : ndarray, shape (n, 4)
        Feedback on [phi, delta, phidot, deltadot] (N m/rad, N m s/rad), SIL folded in.
    G : ndarray, shape (n, 2)
        Feed-forward on [T_phi, T_hand].
    weave_error_bound : float
        Max relative error of the closed-loop weave eigenvalue from interpolation, measured on
        the check grid over ``check_range``.
    check_range : (float, float)
        Speed range of that bound, m/s.
    """

    speeds: NDArray[np.float64]
    F_total: NDArray[np.float64]
    G: NDArray[np.float64]
    weave_error_bound: float = float("nan")
    check_range: tuple[float, float] = (1.0, 8.0)

    def interpolate(self, speeds: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Linear interpolation, clamped at the ends (as the firmware does)."""
        v = np.clip(np.asarray(speeds, dtype=float).reshape(-1), self.speeds[0], self.speeds[-1])
        F = np.stack([np.interp(v, self.speeds, self.F_total[:, j]) for j in range(4)], axis=-1)
        G = np.stack([np.interp(v, self.speeds, self.G[:, j]) for j in range(2)], axis=-1)
        return F, G

    def content_hash(self) -> str:
        """sha256 over the float64 rows (speed, F_total, G), little-endian."""
        rows = np.column_stack([self.speeds, self.F_total, self.G]).astype("<f8")
        return hashlib.sha256(rows.tobytes()).hexdigest()

    def to_dict(self) -> dict[str, Any]:
        return {
            "speeds": self.speeds.tolist(),
            "F_total": self.F_total.tolist(),
            "G": self.G.tolist(),
            "weave_error_bound": self.weave_error_bound,
            "check_range": list(self.check_range),
            "sha256": self.content_hash(),
        }


@dataclass(frozen=True)
class TableController:
    """A :class:`~refbike.dynamics.controllers.Controller` that interpolates a table."""

    table: GainSchedule

    def gains(self, speeds: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return self.table.interpolate(speeds)


def weave_interpolation_error(plant: ParameterSet, controller: Controller, table: GainSchedule, speeds: ArrayLike) -> NDArray[np.float64]:
    """Relative error |lambda_table - lambda_exact| / |lambda_exact| of the closed-loop weave."""
    v = np.asarray(speeds, dtype=float)
    exact = eigen_sweep(ClosedLoop(plant, controller), v, critical_speeds=False).modes["weave"]
    eigs = np.linalg.eigvals(ClosedLoop(plant, TableController(table))(v))
    nearest = eigs[np.arange(v.size), np.argmin(np.abs(eigs - exact[:, None]), axis=1)]
    err = np.abs(nearest - exact) / np.abs(exact)
    return np.where(np.isnan(exact), 0.0, err)


def build_gain_table(
    plant: ParameterSet,
    controller: Controller,
    v_min: float = 1.0,
    v_max: float = 8.0,
    tolerance: float = 0.01,
    initial_step: float = 1.75,
    max_rows: int = 400,
) -> GainSchedule:
    """Tabulate a controller on a grid fine enough for linear interpolation.

    Parameters
    ----------
    plant : ParameterSet
        The bicycle the table will run on (its nominal model).
    controller : Controller
        Exact gains, e.g. :class:`~refbike.dynamics.controllers.ModelMatching`.
    v_min, v_max : float
        Speed range, m/s.
    tolerance : float
        Allowed relative error of the closed-loop weave eigenvalue (0.01 = 1 %).
    initial_step : float
        Starting grid step, m/s.
    max_rows : int
        Refuse grids larger than this (the firmware's table size).

    Returns
    -------
    GainSchedule
        With ``weave_error_bound`` measured on a 2001-point check grid.
    """
    if not 0 < v_min < v_max:
        raise ValueError(f"speeds: need 0 < v_min < v_max, got {v_min}, {v_max}")
    grid = np.linspace(v_min, v_max, max(2, int(np.ceil((v_max - v_min) / initial_step)) + 1))
    # gains have kinks where the controller switches (SIL at v_avg): put rows there
    kinks = [b for b in getattr(controller, "breakpoints", ()) if v_min < b < v_max]
    grid = np.unique(np.concatenate([grid, kinks]))
    target = 0.5 * tolerance  # leave headroom for speeds between check points
    for _ in range(20):
        F, G = controller.gains(grid)
        table = GainSchedule(grid, F, G)
        # check each interval at its quarter points and midpoint
        probes = (grid[:-1, None] + np.diff(grid)[:, None] * np.array([0.25, 0.5, 0.75])).ravel()
        err = weave_interpolation_error(plant, controller, table, probes).reshape(-1, 3).max(axis=1)
        bad = err > target
        if not bad.any():
            break
        grid = np.sort(np.concatenate([grid, (grid[:-1] + np.diff(grid) / 2)[bad]]))
        if grid.size > max_rows:
            raise ValueError(f"gain table would need more than {max_rows} rows for {tolerance:.1%} accuracy")
    check = np.linspace(v_min, v_max, 2001)
    bound = float(np.max(weave_interpolation_error(plant, controller, table, check)))
    return GainSchedule(grid, F, G, weave_error_bound=bound, check_range=(v_min, v_max))
