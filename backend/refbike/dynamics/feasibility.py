"""Physical feasibility of a bicycle, and the nearest feasible matchable reference.

Every constraint is a *margin* that must be non-negative, so the same functions drive the
report (which constraints fail, by how much) and the constrained solve (SLSQP inequality
constraints). Constraints:

- ``mass_positive.<body>``: mR, mB, mH, mF > 0;
- ``inertia_positive.<body>``: the inertia tensor is positive definite (IByy/IHyy when known);
- ``triangle.<body>``: principal moments obey I1 <= I2 + I3 (rear frame and front assembly where
  IByy/IHyy are known; wheels always: Iyy <= 2 Ixx);
- ``wheel_inertia_bound.<wheel>``: Iyy <= m r^2 (no wheel has more polar inertia than a ring);
- ``planar_wheel.<wheel>``: Iyy >= (1 - tol) 2 Ixx (a wheel is nearly a flat disc);
- ``com_above_ground.<body>``: zB < 0 and zH < 0 (z axis down).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from refbike.dynamics.errors import FeasibilityError, MatchingInfeasible, ParameterError
from refbike.dynamics.matching import (
    CONDITIONS,
    SPEED_CONDITIONS,
    SolveAt,
    SolvedReference,
    condition_values,
    matching_residual,
    solve_reference,
    speed_condition_values,
)
from refbike.dynamics.parameters import ParameterSet

__all__ = ["DEFAULT_PLANAR_TOLERANCE", "Violation", "FeasibilityReport", "feasibility_margins", "check_feasibility", "nearest_feasible"]

#: default relative tolerance of the planar-wheel relation Iyy ~ 2 Ixx
DEFAULT_PLANAR_TOLERANCE = 0.25
#: relative slack on the triangle inequality for measured sets (IFyy 0.1289 vs 2 IFxx 0.1288 is
#: measurement rounding, not physics)
TRIANGLE_SLACK = 0.01

Margin = Callable[[Mapping[str, float]], float]


def _xz_eig(ixx: float, izz: float, ixz: float) -> tuple[float, float]:
    mean, half = (ixx + izz) / 2, np.hypot((ixx - izz) / 2, ixz)
    return mean - half, mean + half


def _margins(values: Mapping[str, float], tol: float) -> dict[str, tuple[float, str]]:
    """Every applicable constraint: name -> (margin, description). Margin >= 0 is feasible."""
    p = values
    out: dict[str, tuple[float, str]] = {}
    for body, m in (("rear_wheel", "mR"), ("rear_frame", "mB"), ("front_assembly", "mH"), ("front_wheel", "mF")):
        out[f"mass_positive.{body}"] = (p[m], f"{m} = {p[m]:.6g} kg must be positive")
    for body, (ixx, izz, ixz, iyy) in {
        "rear_frame": ("IBxx", "IBzz", "IBxz", "IByy"),
        "front_assembly": ("IHxx", "IHzz", "IHxz", "IHyy"),
    }.items():
        lo, hi = _xz_eig(p[ixx], p[izz], p[ixz])
        out[f"inertia_positive.{body}"] = (lo, f"{ixx}, {izz}, {ixz} = {p[ixx]:.6g}, {p[izz]:.6g}, {p[ixz]:.6g} kg m^2 give a principal moment of {lo:.6g} kg m^2 (must be positive)")
        if iyy in p:
            i3 = p[iyy]
            out[f"inertia_positive.{body}.{iyy}"] = (i3, f"{iyy} = {i3:.6g} kg m^2 must be positive")
            slack = TRIANGLE_SLACK * (lo + hi + i3) / 2
            worst = min(lo + hi - i3, lo + i3 - hi, hi + i3 - lo) + slack
            out[f"triangle.{body}"] = (worst, f"principal moments {lo:.4g}, {hi:.4g}, {i3:.4g} kg m^2 break the triangle inequality")
    for wheel, (m, r, ixx, iyy) in {"rear_wheel": ("mR", "rR", "IRxx", "IRyy"), "front_wheel": ("mF", "rF", "IFxx", "IFyy")}.items():
        out[f"inertia_positive.{wheel}"] = (min(p[ixx], p[iyy]), f"{ixx}, {iyy} = {p[ixx]:.6g}, {p[iyy]:.6g} kg m^2 must be positive")
        out[f"triangle.{wheel}"] = (2 * p[ixx] * (1 + TRIANGLE_SLACK) - p[iyy], f"{iyy} = {p[iyy]:.6g} exceeds 2 {ixx} = {2 * p[ixx]:.6g} kg m^2 (triangle inequality)")
        out[f"wheel_inertia_bound.{wheel}"] = (p[m] * p[r] ** 2 - p[iyy], f"{iyy} = {p[iyy]:.6g} exceeds {m} {r}^2 = {p[m] * p[r] ** 2:.6g} kg m^2 (more than a ring)")
        out[f"planar_wheel.{wheel}"] = (p[iyy] - (1 - tol) * 2 * p[ixx], f"{iyy} = {p[iyy]:.6g} is {p[iyy] / (2 * p[ixx]):.3g} x 2 {ixx} (a planar wheel has Iyy about 2 Ixx, tolerance {tol:.0%})")
    for body, z in (("rear_frame", "zB"), ("front_assembly", "zH")):
        out[f"com_above_ground.{body}"] = (-p[z], f"{z} = {p[z]:.6g} m puts the centre of mass below the ground (z points down)")
    return out


def feasibility_margins(values: Mapping[str, float], planar_tolerance: float = DEFAULT_PLANAR_TOLERANCE) -> dict[str, float]:
    """Constraint name -> margin (>= 0 is feasible), in the constraint's unit."""
    return {k: m for k, (m, _) in _margins(values, planar_tolerance).items()}


@dataclass(frozen=True)
class Violation:
    """One violated constraint: its name, by how much, and a sentence naming the parameters."""

    constraint: str
    margin: float
    message: str


@dataclass(frozen=True)
class FeasibilityReport:
    """Outcome of :func:`check_feasibility`.

    Attributes
    ----------
    feasible : bool
    violations : list of Violation
    checked : list of str
        Every constraint evaluated.
    skipped : list of str
        Constraints that could not be checked (IByy/IHyy unknown).
    """

    feasible: bool
    violations: list[Violation] = field(default_factory=list)
    checked: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)

    def messages(self) -> list[str]:
        return [f"{v.constraint}: {v.message}" for v in self.violations]


def check_feasibility(params: ParameterSet | Mapping[str, float], planar_tolerance: float = DEFAULT_PLANAR_TOLERANCE) -> FeasibilityReport:
    """Check a bicycle against every physical constraint of this module.

    Parameters
    ----------
    params : ParameterSet or mapping
    planar_tolerance : float
        Relative tolerance of the planar-wheel relation (0.25: Iyy >= 0.75 x 2 Ixx).
    """
    if not 0 <= planar_tolerance < 1:
        raise ParameterError("planar_tolerance", f"must be in [0, 1), got {planar_tolerance}")
    values = params.values if isinstance(params, ParameterSet) else params
    margins = _margins(values, planar_tolerance)
    violations = [Violation(k, float(m), msg) for k, (m, msg) in margins.items() if not m >= 0]
    skipped = [f"triangle.{b} ({n} unknown)" for b, n in (("rear_frame", "IByy"), ("front_assembly", "IHyy")) if n not in values]
    return FeasibilityReport(not violations, violations, list(margins), skipped)


def nearest_feasible(
    plant: ParameterSet,
    changed: Mapping[str, float],
    dependent: Sequence[str],
    solve_at: SolveAt,
    free: Sequence[str] = (),
    planar_tolerance: float = DEFAULT_PLANAR_TOLERANCE,
    margin: float = 1e-6,
) -> SolvedReference:
    """The feasible matchable reference closest to the designer's intent.

    Minimises the squared relative change of the dependent and ``free`` parameters from the
    plant's values, subject to the matching conditions (``solve_at`` a speed or
    ``all_speeds``) and every feasibility margin >= ``margin``.

    Parameters
    ----------
    plant : ParameterSet
    changed : mapping
        The designer's changes (kept fixed).
    dependent : sequence of str
        Parameters solved for matchability.
    solve_at : float or "all_speeds"
    free : sequence of str
        Further parameters the designer allows to move (e.g. ``["IFxx", "IRxx"]``).

    Raises
    ------
    FeasibilityError
        Naming the constraint that stays violated at the best point found.
    """
    if solve_at == "each_speed":
        raise ParameterError("solve_at", "a feasible reference is solved at one speed or at all speeds, not per speed")
    names = tuple(dict.fromkeys([*dependent, *free]))
    clash = [n for n in names if n in changed]
    if clash:
        raise ParameterError(f"free.{clash[0]}", "is also a changed parameter")
    try:
        start = solve_reference(plant, changed, names, solve_at)
    except MatchingInfeasible as exc:
        raise FeasibilityError(f"not matchable even without feasibility constraints: {exc}", exc.failing[0]) from None
    x_plant = np.array([plant[n] for n in names])
    scale = np.maximum(np.abs(x_plant), 1e-2)
    speed = None if solve_at == "all_speeds" else np.array([float(solve_at)])

    def values_of(z: np.ndarray) -> dict[str, float]:
        return {**plant.values, **changed, **dict(zip(names, z * scale))}

    target = condition_values(plant.values) if speed is None else speed_condition_values(plant.values, speed)[0]
    eq_scale = np.maximum(np.abs(target), 1e-9)

    def equality(z: np.ndarray) -> np.ndarray:
        vals = values_of(z)
        got = condition_values(vals) if speed is None else speed_condition_values(vals, speed)[0]
        return (got - target) / eq_scale

    def inequality(z: np.ndarray) -> np.ndarray:
        return np.array(list(feasibility_margins(values_of(z), planar_tolerance).values())) - margin

    z0 = np.array([start.values[n] for n in names]) / scale
    z_plant = x_plant / scale
    constraints = [{"type": "eq", "fun": equality}, {"type": "ineq", "fun": inequality}]
    best = None
    # SLSQP is fast but can stall on this non-convex set; trust-constr is the slower second try
    for method, options in (("SLSQP", {"maxiter": 500, "ftol": 1e-14}), ("trust-constr", {"maxiter": 3000, "gtol": 1e-12, "xtol": 1e-14})):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # trust-constr's quasi-Newton chatter
            result = minimize(lambda z: float(np.sum((z - z_plant) ** 2)), z0, jac=lambda z: 2 * (z - z_plant),
                              method=method, constraints=constraints, options=options)
        vals = values_of(result.x)
        eq_ok = np.max(np.abs(equality(result.x))) < 1e-8
        report = check_feasibility(vals, planar_tolerance)
        best = (result, vals, eq_ok, report)
        if eq_ok and report.feasible:
            break
    result, vals, eq_ok, report = best
    if not (eq_ok and report.feasible):
        if not eq_ok:
            labels = CONDITIONS if speed is None else SPEED_CONDITIONS
            worst = labels[int(np.argmax(np.abs(equality(result.x))))]
            margins = feasibility_margins(vals, planar_tolerance)
            active = [k for k, m in margins.items() if m < 1e-4 * max(1.0, abs(m))]
            binding = f" while {', '.join(active)} hold" if active else ""
            raise FeasibilityError(
                f"{worst} cannot be matched{binding}; free more parameters than {', '.join(names)} "
                f"(the wheels' mass and radius, say) or relax the tolerances", active[0] if active else worst)
        worst_v = min(report.violations, key=lambda v: v.margin)
        raise FeasibilityError(f"{worst_v.constraint} cannot be met while matching with {', '.join(names)} free: {worst_v.message}", worst_v.constraint)
    solved = {n: vals[n] for n in names}
    resid = matching_residual(plant, vals)
    return SolvedReference(plant, dict(changed), names, solve_at, values=solved, residual=float(np.max(np.abs(resid))), residual_per_speed=resid)
