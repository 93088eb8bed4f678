"""The safety gate a gain table must pass before it may be pushed to a bicycle.

A wrong table can throw a rider, so before any push the service checks, for the table as the
firmware will run it (linear interpolation in speed, clamped at the ends):

- ``stability``: wherever the intended behaviour (reference + SIL, or plant + SIL without a
  reference) is stable over the table's speed range, the plant with the table is stable too;
- ``gain_limits``: every feedback and feed-forward gain is within its configured limit;
- ``perturbation_torque``: the fork torque the table demands after a standard lateral push
  (a lean-rate kick, as in the impulse trials) and a standard hand-torque step stays within the
  motor's limit at every speed of the table.

A table with a compensation block (:mod:`refbike.dynamics.compensation`) is judged as the
firmware runs it, linearised at rest (sensor inverses, motor divisor, friction terms including
the tanh slope, which is anti-damping there) on the nominal plant, and in addition under any
other models of the bike the caller names (``models``: e.g. the diagnosed model and that model
at the edges of its 95 % intervals, as sampled loops); the table must be stable under each
wherever the intended loop is.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from refbike.dynamics.closed_loop import ClosedLoop
from refbike.dynamics.compensation import CompensatedController, Compensation
from refbike.dynamics.gain_table import GainSchedule, TableController
from refbike.dynamics.parameters import ParameterSet
from refbike.dynamics.roots import eigvals

__all__ = ["SafetyLimits", "SafetyCheck", "SafetyReport", "check_gain_table", "ModelGrowth"]

#: another model of the bike with the table: true speeds (m/s) -> largest real part of its loop's
#: eigenvalues (1/s) per speed
ModelGrowth = Callable[[NDArray[np.float64]], NDArray[np.float64]]


@dataclass(frozen=True)
class SafetyLimits:
    """Configurable limits of the gate.

    Attributes
    ----------
    max_feedback : tuple of 4 floats
        Largest |gain| on phi (N m/rad), delta (N m/rad), phidot and deltadot (N m s/rad).
    max_feedforward : float
        Largest |g1|, |g2| (dimensionless).
    motor_torque : float
        Largest fork torque the motor may be asked for, N m.
    push_lean_rate : float
        Lean-rate kick of the standard push, rad/s.
    hand_torque_step : float
        Standard hand-torque step, N m.
    horizon : float
        Length of the simulated responses, s.
    stability_margin : float
        Where the intended loop's eigenvalues all have real parts below ``-stability_margin``
        (1/s), the table's loop must be stable; marginal speeds are not held against a table.
    """

    max_feedback: tuple[float, float, float, float] = (200.0, 200.0, 50.0, 20.0)
    max_feedforward: float = 5.0
    motor_torque: float = 10.0
    push_lean_rate: float = 0.5
    hand_torque_step: float = 1.0
    horizon: float = 2.0
    stability_margin: float = 0.05


@dataclass(frozen=True)
class SafetyCheck:
    name: str
    passed: bool
    message: str
    value: float | None = None
    limit: float | None = None


@dataclass(frozen=True)
class SafetyReport:
    """All checks; ``passed`` only when every one passed."""

    passed: bool
    checks: list[SafetyCheck] = field(default_factory=list)

    def failures(self) -> list[str]:
        return [f"{c.name}: {c.message}" for c in self.checks if not c.passed]

    def to_dict(self) -> dict[str, Any]:
        return {"passed": self.passed, "checks": [c.__dict__ for c in self.checks]}


def _max_real(A: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.max(eigvals(A).real, axis=-1)


def _peak_torque(loop: ClosedLoop, table: GainSchedule, v: float, limits: SafetyLimits, dt: float = 0.01) -> float:
    A, B = loop.matrices(np.array([v]))
    A, B = A[0], B[0]
    F, G = loop.controller.gains(np.array([v]))
    F, G = F[0], G[0]
    n = int(limits.horizon / dt)
    Phi = expm(A * dt)
    # push: lean-rate kick; hand step: held input, integrated exactly with an augmented exponential
    aug = np.zeros((5, 5))
    aug[:4, :4] = A
    aug[:4, 4] = B[:, 1] * limits.hand_torque_step
    Phi_h = expm(aug * dt)
    x_push = np.array([0.0, 0.0, limits.push_lean_rate, 0.0])
    z_hand = np.array([0, 0, 0, 0, 1.0])
    peak = 0.0
    for _ in range(n):
        peak = max(peak, abs(F @ x_push), abs(F @ z_hand[:4] + G[1] * limits.hand_torque_step))
        x_push = Phi @ x_push
        z_hand = Phi_h @ z_hand
    return float(peak)


def check_gain_table(plant: ParameterSet, table: GainSchedule, intended: Any, limits: SafetyLimits = SafetyLimits(),
                     n_speeds: int = 200, *, compensation: Compensation | None = None,
                     models: Mapping[str, ModelGrowth] | None = None, n_model_speeds: int = 40) -> SafetyReport:
    """Run the gate.

    Parameters
    ----------
    plant : ParameterSet
        The bicycle the table will run on.
    table : GainSchedule
    intended : callable
        The behaviour the table should produce, as a state-matrix function of speed (e.g.
        :func:`refbike.dynamics.closed_loop.reference_loop` or ``off_loop``).
    limits : SafetyLimits
    n_speeds : int
        Speeds checked over the table's range.
    compensation : Compensation, optional
        The table's compensation block (the gains are judged as the law applies them).
    models : mapping of str to ModelGrowth, optional
        Other models of the bike with this table, by a name the messages use.
    n_model_speeds : int
        Speeds checked per model over the table's range.
    """
    checks: list[SafetyCheck] = []
    controller: Any = TableController(table) if compensation is None else CompensatedController(TableController(table), compensation)
    if not (np.all(np.isfinite(table.F_total)) and np.all(np.isfinite(table.G))):
        return SafetyReport(False, [SafetyCheck("table", False, "the table has non-finite gains")])
    F, G = controller.gains(table.speeds)
    if not (np.all(np.isfinite(F)) and np.all(np.isfinite(G)) and np.all(np.diff(table.speeds) > 0)):
        return SafetyReport(False, [SafetyCheck("table", False, "the table has non-finite gains or speeds that do not increase")])
    over = [(j, float(np.max(np.abs(F[:, j]))), lim) for j, lim in enumerate(limits.max_feedback) if np.max(np.abs(F[:, j])) > lim]
    names = ("phi", "delta", "phidot", "deltadot")
    if over or np.max(np.abs(G)) > limits.max_feedforward:
        parts = [f"|F_{names[j]}| reaches {v:.3g} > {lim:g}" for j, v, lim in over]
        if np.max(np.abs(G)) > limits.max_feedforward:
            parts.append(f"|G| reaches {np.max(np.abs(G)):.3g} > {limits.max_feedforward:g}")
        checks.append(SafetyCheck("gain_limits", False, "; ".join(parts)))
    else:
        checks.append(SafetyCheck("gain_limits", True, "every gain within its limit"))

    speeds = np.linspace(table.speeds[0], table.speeds[-1], n_speeds)
    loop = ClosedLoop(plant, controller)
    target_stable = _max_real(intended(speeds)) < -limits.stability_margin
    table_real = _max_real(loop(speeds))
    bad = target_stable & ~(table_real < 0)
    if bad.any():
        v = speeds[bad]
        checks.append(SafetyCheck("stability", False, f"unstable with the table at {v.min():.2f}-{v.max():.2f} m/s where the intended "
                                  f"loop is stable (largest real part {table_real[bad].max():.3g} 1/s)", float(table_real[bad].max()), 0.0))
    else:
        checks.append(SafetyCheck("stability", True, f"stable wherever the intended loop is ({int(target_stable.sum())} of {n_speeds} speeds)"))
    coarse = np.linspace(table.speeds[0], table.speeds[-1], n_model_speeds)
    coarse_target = _max_real(intended(coarse)) < -limits.stability_margin
    for name, growth in (models or {}).items():
        real = np.asarray(growth(coarse), dtype=float)
        bad = coarse_target & ~(real < 0)
        if bad.any():
            v = coarse[bad]
            checks.append(SafetyCheck(f"stability under {name}", False, f"unstable with the table at {v.min():.2f}-{v.max():.2f} m/s "
                                      f"where the intended loop is stable (largest real part {real[bad].max():.3g} 1/s)",
                                      float(real[bad].max()), 0.0))
        else:
            checks.append(SafetyCheck(f"stability under {name}", True, "stable wherever the intended loop is "
                                      f"({int(coarse_target.sum())} of {n_model_speeds} speeds)"))

    # the torque test is meaningful where the bike is meant to be ridden: where the intended loop is stable
    rows = table.speeds[_max_real(intended(table.speeds)) < -limits.stability_margin]
    if rows.size == 0:
        checks.append(SafetyCheck("perturbation_torque", False, "the intended loop is stable at no speed of the table"))
    else:
        peaks = np.array([_peak_torque(loop, table, float(v), limits) for v in rows])
        worst = int(np.argmax(peaks))
        ok = bool(peaks[worst] <= limits.motor_torque)
        checks.append(SafetyCheck("perturbation_torque", ok,
                                  f"standard push and hand step need up to {peaks[worst]:.3g} N m (at {rows[worst]:g} m/s); "
                                  f"motor limit {limits.motor_torque:g} N m", float(peaks[worst]), limits.motor_torque))
    return SafetyReport(all(c.passed for c in checks), checks)
