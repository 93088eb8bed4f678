"""Matchability with steer torque alone and the dependent-parameter solver.

With only the steer torque actuated, the lean torque of plant and reference is the same, so the
lean (first) row of the equations of motion must agree by itself. Multiplied out, the six
conditions are equality of M11, M12, C1_12, K0_11, K0_12 and K2_12 (C1_11 = K2_11 = 0 always).

At one speed v the stiffness terms only appear as ``g K0 + v^2 K2`` and the damping as ``v C1``,
so a reference solved at one speed satisfies five combined equations there (``K_12`` below
stands for ``g K0_12 + v^2 K2_12``) and, in general, no others. Three ways to solve
(``solve_at``):

- a number: the five combined equations at that speed (the thesis's Table 3-1 reference);
- ``"each_speed"``: re-solved at every speed (the thesis firmware), so the reference varies with v;
- ``"all_speeds"``: one constant reference satisfying all six conditions; raises
  :class:`MatchingInfeasible` naming the condition when the dependent set cannot do it, with
  suggested sets that can.

The solver is a damped Gauss-Newton iteration with minimum-norm steps on scaled variables
(so an under-determined set changes the design as little as possible), vectorised over speeds,
with exact Jacobians from complex-step differentiation of the analytic benchmark matrices.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from refbike.dynamics.errors import MatchingInfeasible, ParameterError
from refbike.dynamics.parameters import OPTIONAL_NAMES, REQUIRED_NAMES, ParameterSet
from refbike.dynamics.whipple import benchmark_matrices

__all__ = [
    "CONDITIONS",
    "SPEED_CONDITIONS",
    "RESIDUAL_SPEEDS",
    "SolveAt",
    "SolvedReference",
    "condition_values",
    "speed_condition_values",
    "matching_residual",
    "solve_reference",
    "suggest_dependent_sets",
]

#: the six speed-independent lean-row conditions
CONDITIONS: tuple[str, ...] = ("M11", "M12", "C1_12", "K0_11", "K0_12", "K2_12")
#: the five conditions at one speed (K_12 = g K0_12 + v^2 K2_12; C1_12 is multiplied by v, K0_11 by g)
SPEED_CONDITIONS: tuple[str, ...] = ("M11", "M12", "C1_12", "K0_11", "K_12")
#: the speed grid over which the contract reports the residual, m/s
RESIDUAL_SPEEDS: NDArray[np.float64] = np.linspace(0.5, 8.0, 76)

SolveAt = float | Literal["each_speed", "all_speeds"]

_STEP = 1e-30  # complex-step size
_TOL = 1e-13  # scaled residual accepted as exact
#: parameters a designer may not make dependent (not design quantities, or not in the linear model)
_NOT_DEPENDENT = frozenset({"g"}) | OPTIONAL_NAMES


def condition_values(values: Mapping[str, Any]) -> NDArray[Any]:
    """The six lean-row entries, stacked on the last axis (shape batch + (6,))."""
    m = benchmark_matrices(values)
    entries = (m.M[..., 0, 0], m.M[..., 0, 1], m.C1[..., 0, 1], m.K0[..., 0, 0], m.K0[..., 0, 1], m.K2[..., 0, 1])
    return np.stack(np.broadcast_arrays(*entries), axis=-1)


def speed_condition_values(values: Mapping[str, Any], speeds: ArrayLike) -> NDArray[Any]:
    """The five lean-row entries that matter at speed v (shape broadcast(batch, speeds) + (5,)).

    ``[M11, M12, v C1_12, g K0_11, g K0_12 + v^2 K2_12]``.
    """
    six = condition_values(values)
    v = np.asarray(speeds)
    g = np.asarray(values["g"])
    shape = np.broadcast_shapes(six.shape[:-1], v.shape)
    six = np.broadcast_to(six, shape + (6,))
    return np.stack(
        [six[..., 0], six[..., 1], v * six[..., 2], g * six[..., 3], g * six[..., 4] + v**2 * six[..., 5]], axis=-1
    )


def matching_residual(plant: ParameterSet, reference: ParameterSet | Mapping[str, Any], speeds: ArrayLike = RESIDUAL_SPEEDS) -> NDArray[np.float64]:
    """Per-speed violation of the combined conditions, reference minus plant.

    Parameters
    ----------
    plant : ParameterSet
    reference : ParameterSet or mapping of name to float or array (n,)
        A constant reference, or one varying with speed (arrays over ``speeds``).
    speeds : array_like, shape (n,)
        m/s.

    Returns
    -------
    ndarray, shape (n, 5)
        Columns :data:`SPEED_CONDITIONS` (kg m^2, kg m^2, kg m^2/s, kg m^2/s^2, kg m^2/s^2).
    """
    ref = reference.values if isinstance(reference, ParameterSet) else reference
    speeds = np.asarray(speeds, dtype=float)
    return speed_condition_values(ref, speeds) - speed_condition_values(plant.values, speeds)


@dataclass(frozen=True)
class SolvedReference:
    """A reference bicycle that can be matched with steer torque alone.

    Attributes
    ----------
    plant : ParameterSet
        The controlled bicycle.
    changed : dict of str to float
        What the designer changed (SI units).
    dependent : tuple of str
        Parameters solved so the matching conditions hold.
    solve_at : float or "each_speed" or "all_speeds"
    values : dict of str to float
        Solved dependent values for a constant reference. For ``each_speed`` the values at the
        speeds of ``speeds`` are in ``per_speed``.
    speeds : ndarray or None
        The speed grid of ``per_speed`` (``each_speed`` only), m/s.
    per_speed : dict of str to ndarray
        Dependent values per speed (``each_speed`` only).
    residual : float
        Max abs violation of the combined conditions over :data:`RESIDUAL_SPEEDS`.
    residual_per_speed : ndarray, shape (76, 5)
        The violation per speed and condition over :data:`RESIDUAL_SPEEDS`.
    """

    plant: ParameterSet
    changed: dict[str, float]
    dependent: tuple[str, ...]
    solve_at: SolveAt
    values: dict[str, float] = field(default_factory=dict)
    speeds: NDArray[np.float64] | None = None
    per_speed: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    residual: float = 0.0
    residual_per_speed: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 5)))

    @property
    def varies_with_speed(self) -> bool:
        return self.solve_at == "each_speed"

    def reference(self, name: str | None = None) -> ParameterSet:
        """The constant reference as a parameter set (not for ``each_speed``)."""
        if self.varies_with_speed:
            raise ValueError("solve_at: an each_speed reference differs per speed; use reference_at(v)")
        return self.plant.with_values({**self.changed, **self.values}, name=name or f"reference of {self.plant.name}")

    def reference_at(self, v: float) -> ParameterSet:
        """The reference bicycle at speed ``v`` (m/s)."""
        if not self.varies_with_speed:
            return self.reference()
        vals = self.values_at(np.array([v]))
        return self.plant.with_values({**self.changed, **{k: float(a[0]) for k, a in vals.items()}}, name=f"reference at {v:g} m/s")

    def values_at(self, speeds: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """Dependent values at ``speeds`` (arrays of shape (n,)); re-solved for ``each_speed``."""
        speeds = np.asarray(speeds, dtype=float).reshape(-1)
        if not self.varies_with_speed:
            return {k: np.full(speeds.shape, v) for k, v in self.values.items()}
        x0 = None
        if self.speeds is not None and self.speeds.size:
            x0 = np.stack([np.interp(speeds, self.speeds, self.per_speed[k]) for k in self.dependent], axis=-1)
        x, _ = _newton(self.plant, self.changed, self.dependent, speeds, x0)
        return {k: x[:, j] for j, k in enumerate(self.dependent)}

    def reference_values(self, speeds: ArrayLike) -> dict[str, Any]:
        """All reference parameter values, dependent ones as arrays over ``speeds`` when they vary."""
        base = {**self.plant.values, **self.changed}
        if not self.varies_with_speed:
            return {**base, **self.values}
        return {**base, **self.values_at(speeds)}


def _validate(plant: ParameterSet, changed: Mapping[str, float], dependent: Sequence[str]) -> tuple[dict[str, float], tuple[str, ...]]:
    changed = {k: float(v) for k, v in changed.items()}
    plant.with_values(changed)  # validates names and ranges of the changes
    dep = tuple(dependent)
    if not dep:
        raise ParameterError("dependent", "name at least one dependent parameter")
    for name in dep:
        if name in _NOT_DEPENDENT or name not in REQUIRED_NAMES:
            why = "does not enter the linear model" if name in OPTIONAL_NAMES else "cannot be a dependent parameter"
            raise ParameterError(f"dependent.{name}", why)
        if name in changed:
            raise ParameterError(f"dependent.{name}", "is also a changed parameter")
    if len(set(dep)) != len(dep):
        raise ParameterError("dependent", "names a parameter twice")
    return changed, dep


def _equations(plant: ParameterSet, changed: Mapping[str, float], dependent: tuple[str, ...], x: NDArray[Any], speeds: NDArray[np.float64] | None) -> NDArray[Any]:
    """Reference-minus-plant conditions with dependent values ``x`` (..., k); speeds None = six."""
    values: dict[str, Any] = {**plant.values, **changed}
    for j, name in enumerate(dependent):
        values[name] = x[..., j]
    if speeds is None:
        return condition_values(values) - condition_values(plant.values)
    return speed_condition_values(values, speeds) - speed_condition_values(plant.values, speeds)


def _newton(
    plant: ParameterSet,
    changed: Mapping[str, float],
    dependent: tuple[str, ...],
    speeds: NDArray[np.float64] | None,
    x0: NDArray[np.float64] | None = None,
    max_iter: int = 60,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Solve the conditions for the dependent values, vectorised over speeds.

    Returns the solution (n, k) (or (1, k) when ``speeds`` is None) and the final scaled
    residual (n, m).
    """
    k = len(dependent)
    n = 1 if speeds is None else speeds.shape[0]
    start = np.array([plant[d] for d in dependent])
    x = np.tile(start, (n, 1)) if x0 is None else np.array(x0, dtype=float).reshape(n, k)
    xscale = np.maximum(np.abs(start), 1e-2)
    sp = None if speeds is None else speeds[:, None]  # broadcast against perturbation directions
    plant_eq = condition_values(plant.values) if speeds is None else speed_condition_values(plant.values, speeds)
    eq_scale = np.maximum(np.abs(np.broadcast_to(plant_eq, (n, plant_eq.shape[-1]))), 1e-9)
    eye = np.eye(k) * _STEP * 1j
    for _ in range(max_iter):
        xc = x[:, None, :] * (1 + 0j) + eye[None, :, :] * xscale  # (n, k, k): direction j
        f = _equations(plant, changed, dependent, xc, sp)  # (n, k, m)
        res = f[:, 0, :].real / eq_scale
        jac = (f.imag / _STEP).transpose(0, 2, 1) / eq_scale[..., None]  # (n, m, k), wrt x / xscale
        if np.max(np.abs(res)) < _TOL:
            break
        step = np.einsum("nkm,nm->nk", np.linalg.pinv(jac, rcond=1e-10), res)
        # damped: halve the step while it does not reduce the residual
        t = np.ones((n, 1))
        for _ in range(30):
            trial = x - t * step * xscale
            new = _equations(plant, changed, dependent, trial, speeds).real / eq_scale
            worse = np.sum(new**2, -1) > np.sum(res**2, -1) * (1 - 1e-4 * t[:, 0])
            if not worse.any():
                break
            t[worse] *= 0.5
        stalled = np.all(t < 1e-6)
        converged = np.allclose(trial, x, rtol=1e-16, atol=0)
        x = trial
        if stalled or converged:
            break
    res = _equations(plant, changed, dependent, x, speeds).real / eq_scale
    return x, res


def _dependence(plant: ParameterSet, changed: Mapping[str, float], names: Sequence[str]) -> NDArray[np.float64]:
    """|d condition / d parameter| (6, len(names)), relative, at the changed design."""
    names = tuple(names)
    x = np.array([{**plant.values, **changed}[n] for n in names])
    xs = np.maximum(np.abs(x), 1e-2)
    xc = x[None, :] * (1 + 0j) + np.eye(len(names)) * _STEP * 1j * xs
    f = _equations(plant, changed, names, xc, None)
    scale = np.maximum(np.abs(condition_values(plant.values)), 1e-9)
    return np.abs(f.imag / _STEP).T / scale[:, None]


def suggest_dependent_sets(
    plant: ParameterSet, changed: Mapping[str, float], dependent: Sequence[str], limit: int = 5
) -> list[dict[str, Any]]:
    """Dependent sets that match at all speeds, ranked by how little they change the design.

    Candidates are the given set plus one parameter, and the given set with one parameter
    swapped for another. The cost is the root-sum-square relative change of the solved
    dependent values from the plant's.

    Returns
    -------
    list of dict
        ``dependent`` (list of names), ``values`` (solved), ``change`` (relative RSS), best first.
    """
    changed, dep = _validate(plant, changed, dependent)
    pool = [n for n in REQUIRED_NAMES if n not in _NOT_DEPENDENT and n not in changed and n not in dep]
    candidates = [dep + (extra,) for extra in pool]
    candidates += [tuple(extra if d == old else d for d in dep) for old in dep for extra in pool]
    # a condition that no candidate parameter moves cannot be repaired: skip such sets unsolved
    names = list(dep) + pool
    moves = dict(zip(names, (_dependence(plant, changed, names) > 1e-12).T))
    x_all, res_all = _newton(plant, changed, dep, None)
    needed = np.abs(res_all[0]) >= 1e-10
    found = []
    for cand in candidates:
        if needed.any() and not np.all(np.any([moves[n] for n in cand], axis=0)[needed]):
            continue
        x, res = _newton(plant, changed, cand, None)
        if np.max(np.abs(res)) >= 1e-10 or not np.all(np.isfinite(x)):
            continue
        start = np.array([plant[n] for n in cand])
        rel = (x[0] - start) / np.maximum(np.abs(start), 1e-2)
        found.append({"dependent": list(cand), "values": dict(zip(cand, map(float, x[0]))), "change": float(np.sqrt(np.sum(rel**2)))})
    found.sort(key=lambda s: (round(s["change"], 9), len(s["dependent"])))
    return found[:limit]


def solve_reference(
    plant: ParameterSet,
    changed: Mapping[str, float],
    dependent: Sequence[str],
    solve_at: SolveAt,
    speeds: ArrayLike | None = None,
) -> SolvedReference:
    """Solve the dependent parameters so the reference can be matched with steer torque alone.

    Parameters
    ----------
    plant : ParameterSet
        The controlled bicycle.
    changed : mapping of str to float
        The designer's changes (SI units), e.g. ``{"c": 0.0763}``.
    dependent : sequence of str
        Parameters to solve for, e.g. ``["IRyy", "IBxx", "IBxz", "IFyy", "zB"]``.
    solve_at : float, "each_speed" or "all_speeds"
        See the module docstring.
    speeds : array_like, optional
        Speed grid (m/s) on which ``each_speed`` values are tabulated; defaults to
        :data:`RESIDUAL_SPEEDS`.

    Returns
    -------
    SolvedReference

    Raises
    ------
    MatchingInfeasible
        When the conditions cannot be met; ``failing`` names the conditions and ``suggestions``
        lists dependent sets that can match at all speeds.
    ParameterError
        For unknown names, a parameter both changed and dependent, or a bad ``solve_at``.
    """
    changed, dep = _validate(plant, changed, dependent)
    if solve_at == "all_speeds":
        x, res = _newton(plant, changed, dep, None)
        bad = [CONDITIONS[i] for i in np.nonzero(np.abs(res[0]) >= 1e-10)[0]]
        if bad or not np.all(np.isfinite(x)):
            raise _infeasible(plant, changed, dep, bad or list(CONDITIONS), "at all speeds")
        values = dict(zip(dep, map(float, x[0])))
        resid = matching_residual(plant, {**plant.values, **changed, **values})
        return SolvedReference(plant, changed, dep, solve_at, values=values, residual=float(np.max(np.abs(resid))), residual_per_speed=resid)
    if solve_at == "each_speed":
        grid = RESIDUAL_SPEEDS if speeds is None else np.asarray(speeds, dtype=float).reshape(-1)
        x, res = _solve_each(plant, changed, dep, grid)
        if np.max(np.abs(res)) >= 1e-10 or not np.all(np.isfinite(x)):
            worst = int(np.argmax(np.max(np.abs(res), axis=1)))
            bad = [SPEED_CONDITIONS[i] for i in np.nonzero(np.abs(res[worst]) >= 1e-10)[0]]
            raise _infeasible(plant, changed, dep, bad, f"at {grid[worst]:g} m/s")
        per_speed = {k: x[:, j] for j, k in enumerate(dep)}
        ref = SolvedReference(plant, changed, dep, solve_at, speeds=grid, per_speed=per_speed)
        resid = matching_residual(plant, ref.reference_values(RESIDUAL_SPEEDS))
        return SolvedReference(plant, changed, dep, solve_at, speeds=grid, per_speed=per_speed, residual=float(np.max(np.abs(resid))), residual_per_speed=resid)
    try:
        v0 = float(solve_at)
    except (TypeError, ValueError):
        raise ParameterError("solve_at", f"must be a speed in m/s, 'each_speed' or 'all_speeds', got {solve_at!r}") from None
    if not 0 < v0 <= 30:
        raise ParameterError("solve_at", f"speed {v0} m/s is outside (0, 30] m/s")
    x, res = _newton(plant, changed, dep, np.array([v0]))
    bad = [SPEED_CONDITIONS[i] for i in np.nonzero(np.abs(res[0]) >= 1e-10)[0]]
    if bad or not np.all(np.isfinite(x)):
        raise _infeasible(plant, changed, dep, bad or list(SPEED_CONDITIONS), f"at {v0:g} m/s")
    values = dict(zip(dep, map(float, x[0])))
    resid = matching_residual(plant, {**plant.values, **changed, **values})
    return SolvedReference(plant, changed, dep, v0, values=values, residual=float(np.max(np.abs(resid))), residual_per_speed=resid)


def _solve_each(plant: ParameterSet, changed: dict[str, float], dep: tuple[str, ...], grid: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Solve at every speed; warm-start from the solution at the grid's middle speed."""
    mid = np.array([grid[len(grid) // 2]])
    x_mid, _ = _newton(plant, changed, dep, mid)
    return _newton(plant, changed, dep, grid, np.tile(x_mid[0], (len(grid), 1)))


def _infeasible(plant: ParameterSet, changed: dict[str, float], dep: tuple[str, ...], bad: list[str], where: str) -> MatchingInfeasible:
    dependence = _dependence(plant, changed, dep)
    free = {c for i, c in enumerate(CONDITIONS) if np.max(dependence[i]) < 1e-12}
    details = []
    for cond in bad:
        names = {"K_12": ("K0_12", "K2_12")}.get(cond, (cond,))
        untouched = [n for n in names if n in free]
        if untouched:
            details.append(f"{' and '.join(untouched)} depends on none of {', '.join(dep)}")
        else:
            details.append(f"{cond} stays violated")
    suggestions = suggest_dependent_sets(plant, changed, dep)
    hint = ""
    if suggestions:
        hint = "; sets that can: " + "; ".join("{" + ", ".join(s["dependent"]) + "}" for s in suggestions[:3])
    failing = sorted({n for c in bad for n in {"K_12": ("K0_12", "K2_12")}.get(c, (c,)) if n in free} or set(bad))
    message = f"cannot match {where} with dependent {{{', '.join(dep)}}}: {'; '.join(details)}{hint}"
    return MatchingInfeasible(message, failing=failing, suggestions=suggestions)
