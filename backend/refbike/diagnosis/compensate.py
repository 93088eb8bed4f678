"""Compensation design: from a design and a diagnosed model, the table the firmware should run.

The diagnosed model (a report's best entry: effects, values, 95 % intervals) says how the real
bike differs from its nominal model. :func:`design_compensation` turns that into a gain table
with a compensation block (contract section 5) in four steps:

1. **Inversion** of what a static map undoes exactly: fork encoder and lean-rate gyro scales,
   the speed sensor's slope and offset, the motor torque factor (the law divides by each), and
   viscous steer friction (added back exactly: ``c deltadot_c``).
2. **Coulomb friction** gets ``tau_c tanh(deltadot_c / width)`` with ``tau_c`` =
   :data:`COULOMB_FRACTION` of the estimate, capped at the lower end of its 95 % interval.
   Why a fraction: by the describing function, true friction ``tau sign(deltadot)`` acts at
   steer-rate amplitude A like damping ``4 tau / (pi A)`` and the compensation like at most
   ``4 tau_c / (pi A)`` (``|tanh| < 1``), so for ``tau_c < tau`` the net friction stays
   dissipative at *every* amplitude and the compensated weave is never less damped than the
   frictionless one. 0.9 leaves 10 % for a friction that drifts with temperature and load, and
   the interval cap keeps ``tau_c < tau`` with 97.5 % confidence when the estimate is poor.
   The ``width`` (:func:`_choose_coulomb`) bounds the term's slope at rest ``s = tau_c / width``,
   which is also the largest value its describing function takes: with ``s`` below every row's
   fork-rate anti-damping margin ``m(v)`` (:func:`fork_rate_margin`), ``-1/N(A)`` of the net
   friction never reaches the loop's Nyquist curve, so no limit cycle forms whatever the true
   friction is (none at all included: a wrong diagnosis), and the gate's linearisation at rest
   passes. The design keeps ``s <= SLOPE_SHARE m(v)``, re-designs the rows short of that margin
   (near the speed where the reference stops decaying), and tries slopes from the largest down:
   of those whose predicted weave, at every ridden speed and every amplitude of
   :data:`FRICTION_AMPLITUDES`, is no worse than without the tanh term (and better on average),
   the one with the lowest mean error is kept (a larger slope cancels more of the friction but
   may need more rows re-designed for its margin, which costs them weave); if none helps, no
   Coulomb friction is compensated and the notes say so. Where a
   re-designed row (designed without the friction, below) is farther from the reference with
   the friction left over than the matching row, the matching row is kept: the hold and the
   backward difference make the frictionless sampled loop less damped than the reference, and
   the re-design's added damping then stacks on the friction's.
3. **Parameter errors**: the matching is re-solved against the corrected plant (same changed
   and dependent parameters and ``solve_at``); if that is impossible the design's reference is
   matched on the steer row against the corrected plant instead (the lean row is the bike's own:
   steer torque cannot change it).
4. **What no map inverts** (delay, tyre slip, a lean row that differs, and the 100 Hz hold and
   backward-difference fork rate themselves): every table row's gains are re-designed with
   ``scipy.optimize.least_squares`` against the sampled 100 Hz loop of the diagnosed model so its
   weave eigenvalue, and its Bode gains to lean rate and fork angle at 1-3 Hz, come as close as
   possible to reference + SIL at that speed, while the row stays stable without friction with
   the tanh slope at rest and on the nominal bike. The residual Coulomb friction is left out of
   that design: it depends on the amplitude of the motion, and gains tuned against it at one
   amplitude (a first version did, at 0.5 rad/s) made the bench's recorded weave worse than the
   plain table's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares

from refbike.dynamics.closed_loop import ClosedLoop, frequency_response, reference_loop
from refbike.dynamics.compensation import CompensatedController, Compensation
from refbike.dynamics.controllers import ModelMatching
from refbike.dynamics.gain_table import GainSchedule, TableController
from refbike.dynamics.matching import solve_reference
from refbike.dynamics.modes import eigen_sweep

from .discrete import discrete_bode, discrete_weave, sampled_loop
from .effects import Effect, make_effect
from .perturbation import Perturbation, perturbation
from .predict import Model

__all__ = ["COULOMB_FRACTION", "DiagnosedModel", "diagnosed_model", "CompensationDesign", "design_compensation",
           "fork_rate_margin", "loop_growth", "tanh_describing_damping", "residual_coulomb", "predicted_weaves",
           "FRICTION_AMPLITUDES"]

#: share of the estimated Coulomb friction the law cancels (module docstring: the describing-function argument)
COULOMB_FRACTION = 0.9
#: narrowest tanh width, rad/s (about the fork-rate noise of a backward difference at 100 Hz)
MIN_COULOMB_WIDTH = 0.02
#: steer-rate amplitude at which the friction's describing function is evaluated for the report, rad/s
DESIGN_AMPLITUDE = 0.5
#: steer-rate amplitudes (rad/s) over which a Coulomb compensation must not be worse than the plain
#: table at any ridden speed: a push's weave sweeps through them as it decays
FRICTION_AMPLITUDES = (0.25, 0.5, 1.0, 2.0)
#: share of the fork-rate anti-damping margin the tanh slope at rest may use (the rest is kept for
#: what the linearisation misses: interpolation between rows, noise on the backward difference)
SLOPE_SHARE = 0.5
#: where the intended loop decays faster than this (1/s) the gate holds the table to stability
GATE_DECAY = 0.05
#: weave errors closer than this (relative) count as equal when comparing with the plain table
ERROR_TOLERANCE = 1e-3
#: speeds where reference + SIL decays at least this fast (1/s) are the ones the bike is ridden at:
#: the Coulomb width keeps its margin there (a reference that barely decays has no margin to give)
RIDDEN_DECAY = 0.25
#: decay rate (1/s) a row must keep in the gate's frictionless linearisation where the target is stable
SAFE_DECAY = 0.1
#: Bode frequencies the rows are designed for, Hz
DESIGN_FREQUENCIES = (1.0, 1.5, 2.0, 2.5, 3.0)
#: scales of the design residuals: 0.5 % of the weave eigenvalue, 0.5 dB
WEAVE_SCALE = 0.005
BODE_SCALE_DB = 0.5


def coulomb_describing_damping(tau: float, amplitude: float) -> float:
    """Equivalent viscous damping of ``tau sign(deltadot)`` at steer-rate amplitude A, N m s/rad."""
    return 0.0 if tau <= 0 else 4.0 * tau / (math.pi * max(amplitude, 1e-3))


def tanh_describing_damping(tau: float, width: float, amplitude: float) -> float:
    """Equivalent viscous damping of ``tau tanh(deltadot / width)`` at steer-rate amplitude A.

    ``N(A) = 1/(pi A^2) int_0^{2 pi} tau tanh(A sin t / width) A sin t dt`` (midpoint rule, 256 points).
    """
    if tau <= 0:
        return 0.0
    a = max(amplitude, 1e-6)
    t = (np.arange(256) + 0.5) * 2 * math.pi / 256
    return float(np.mean(tau * np.tanh(a * np.sin(t) / width) * np.sin(t)) * 2 / a)


@dataclass(frozen=True)
class DiagnosedModel:
    """A report's best model: its effects, the 95 % intervals and what the motor factor scales.

    Attributes
    ----------
    effects : tuple of Effect
    intervals : tuple of dict
        Per effect, parameter -> (low, high) in the contract's units.
    motor_scope : str
    source : str
        Where it came from (e.g. the report's label), for the table's ``source``.
    alternatives : tuple of (str, tuple of Effect)
        Other models the recordings allow about as well (by name): with the verdict
        ``within_parameter_uncertainty``, the plant at the values within its stated uncertainty
        that account for the recordings. The gate judges the table under them too.
    """

    effects: tuple[Effect, ...] = ()
    intervals: tuple[Mapping[str, tuple[float, float]], ...] = ()
    motor_scope: str = "all"
    source: str = ""
    alternatives: tuple[tuple[str, tuple[Effect, ...]], ...] = ()

    def model(self, effects: Sequence[Effect] | None = None) -> Model:
        p = perturbation(self.effects if effects is None else effects)
        return Model(perturbation=p, coulomb=p.coulomb, motor_scope=self.motor_scope)

    @property
    def perturbation(self) -> Perturbation:
        return self.model().perturbation

    def edges(self) -> list[tuple[str, Model]]:
        """The model with each parameter in turn at each end of its 95 % interval (clipped to its bounds)."""
        out: list[tuple[str, Model]] = []
        for i, (effect, ci) in enumerate(zip(self.effects, self.intervals)):
            for key, (lo, hi) in ci.items():
                for end, value in (("low", lo), ("high", hi)):
                    params = dict(effect.parameters)
                    params[key] = float(value)
                    try:
                        moved = _clipped_effect(effect.name, params)
                    except ValueError:
                        continue
                    effects = list(self.effects)
                    effects[i] = moved
                    out.append((f"{effect.name}.{key} at the {end} end of its 95 % interval ({value:.4g})", self.model(effects)))
        return out


def _clipped_effect(name: str, params: dict[str, float]) -> Effect:
    from .effects import EFFECT_TYPES
    cls = EFFECT_TYPES[name]
    bounds = getattr(cls, "BOUNDS", {})
    if name != "parameter_error":
        params = {k: float(np.clip(v, *bounds[k])) if k in bounds else v for k, v in params.items()}
    return make_effect(name, params)


def diagnosed_model(report: Mapping[str, Any], entry: int = 0) -> DiagnosedModel:
    """The model of a diagnosis report's ranking entry (default the best).

    Raises
    ------
    ValueError
        When the report has no ranking or an entry names an unknown effect.
    """
    ranking = report.get("ranking") if isinstance(report, Mapping) else None
    if not isinstance(ranking, list) or not ranking:
        raise ValueError("report: has no ranking, so there is no diagnosed model to compensate")
    if report.get("verdict") == "no_significant_mismatch":
        return DiagnosedModel(source="no significant mismatch")
    alternatives: tuple[tuple[str, tuple[Effect, ...]], ...] = ()
    if report.get("verdict") == "within_parameter_uncertainty":
        # The recordings still miss the reference: the best model is compensated (a first version
        # compensated nothing here, and a 15 % gyro scale the ranking named at 1.15 +/- 0.01 stayed
        # on the bike), while the plant within its stated uncertainty, which accounts for the
        # recordings about as well, is kept as an alternative the gate judges the table under.
        null = ((report.get("parameter_uncertainty") or {}).get("null") or {}).get("values") or {}
        try:
            alt = tuple(make_effect("parameter_error", {str(k): float(v)}) for k, v in null.items())
        except (TypeError, ValueError):
            alt = ()
        if alt:
            alternatives = (("the plant within its stated parameter uncertainty", alt),)
    best = ranking[entry]
    effects, intervals, scope = [], [], "all"
    for k, e in enumerate(best.get("effects", [])):
        try:
            name = e["effect"]
            kw = {"scope": str(e.get("scope", "all"))} if name == "motor_torque_gain" else {}
            effect = make_effect(name, e["parameters"], **kw)
        except (KeyError, TypeError) as exc:
            raise ValueError(f"report: ranking[{entry}].effects[{k}] lacks {exc}") from None
        effects.append(effect)
        ci = {key: (float(v[0]), float(v[1])) for key, v in (e.get("ci95") or {}).items()}
        intervals.append(ci)
        if name == "motor_torque_gain":
            scope = kw["scope"]
    source = best.get("label", "")
    if report.get("verdict") == "within_parameter_uncertainty":
        source = f"{source} (within parameter uncertainty: the plant's stated uncertainty could also account for it)"
    return DiagnosedModel(tuple(effects), tuple(intervals), scope, source, alternatives)


@dataclass(frozen=True)
class _Row:
    """One table row as a controller (the same gains at every speed)."""

    F: NDArray[np.float64]
    G: NDArray[np.float64]

    def gains(self, speeds: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        n = np.asarray(speeds, dtype=float).reshape(-1).size
        return np.tile(self.F, (n, 1)), np.tile(self.G, (n, 1))


def _true_speed(comp: Compensation, p: Perturbation, v_c: float) -> float:
    """The true speed at which the law's corrected speed is ``v_c``."""
    return float((v_c * comp.speed_slope + comp.speed_offset - p.speed_offset) / p.speed_slope)


def _friction_residual(model: Model, comp: Compensation, amplitude: float) -> float:
    """Net equivalent steer damping of the true Coulomb friction minus its compensation, N m s/rad."""
    p = model.perturbation
    gain = p.motor_gain / comp.motor_torque_gain * p.fork_scale / comp.fork_encoder_scale
    seen = amplitude * p.fork_scale / comp.fork_encoder_scale
    return coulomb_describing_damping(model.coulomb, amplitude) - gain * tanh_describing_damping(comp.coulomb_tau, comp.coulomb_width, seen)


def residual_coulomb(model: Model, comp: Compensation, amplitude: float) -> float:
    """The Coulomb friction the compensation leaves at steer-rate amplitude ``amplitude``, N m.

    The dry friction whose describing function equals the net damping of the true friction
    minus its tanh compensation there (0 where the compensation cancels all of it or more).
    """
    return max(_friction_residual(model, comp, amplitude) * math.pi * max(amplitude, 1e-3) / 4.0, 0.0)


def _loop(nominal: Any, controller: Any, comp: Compensation | None, model: Model, v_true: float, amplitude: float,
          rate_hz: float, extra: float = 0.0, slope: bool = False) -> Any:
    if comp is None:
        friction = coulomb_describing_damping(model.coulomb, amplitude)
        ctl = controller
    else:
        friction = _friction_residual(model, comp, amplitude) if not slope else 0.0
        ctl = CompensatedController(controller, comp, coulomb_slope=slope)
    return sampled_loop(nominal, ctl, v_true, model.perturbation, extra_viscous=friction + extra,
                        motor_scope=model.motor_scope, rate_hz=rate_hz, fork_rate="backward_difference")


def loop_growth(loop: Any) -> float:
    """Largest real part of the sampled loop's s-plane eigenvalues, 1/s."""
    mu = np.abs(np.linalg.eigvals(loop.M))
    return float(np.log(max(float(np.max(mu)), 1e-300)) / loop.T)


def fork_rate_margin(nominal: Any, F: NDArray[np.float64], G: NDArray[np.float64], comp: Compensation, model: Model,
                     v_c: float, rate_hz: float = 100.0, high: float = 2.0) -> float:
    """Anti-damping on the law's fork-rate gain (N m s/rad) one table row tolerates before its loop
    loses stability, with no Coulomb friction and no tanh term (bisection; 0 if unstable already).

    The least of three loops at the row's corrected speed ``v_c`` (m/s): the gate's continuous loop
    on the nominal plant, the sampled 100 Hz loop on the nominal bike and the sampled loop of the
    diagnosed model. The anti-damping is added where the law adds ``c deltadot_c``, so it compares
    directly with the tanh term's slope at rest ``tau / width``.

    Parameters
    ----------
    nominal : ParameterSet
        The plant the design is for.
    F, G : ndarray, shapes (4,), (2,)
        The row's ``F_total`` (N m/rad, N m s/rad) and ``G`` (dimensionless).
    comp : Compensation
        The table's block (its Coulomb term is left out).
    model : Model
        The diagnosed model (its Coulomb friction is left out).
    v_c : float
        The row's corrected speed, m/s.
    rate_hz : float
        Loop rate, Hz.
    high : float
        Largest margin looked for, N m s/rad.

    Returns
    -------
    float
        The margin, N m s/rad (``high`` if the loop stands that much).
    """
    p = model.perturbation
    linear = Model(replace(p, coulomb=0.0), 0.0, model.motor_scope)
    base = replace(comp, coulomb_tau=0.0)
    row = _Row(np.asarray(F, dtype=float), np.asarray(G, dtype=float))
    v_nominal = _true_speed(comp, Perturbation(), v_c)
    v_true = _true_speed(comp, p, v_c)

    def stable(c: float) -> bool:
        cc = replace(base, steer_viscous_friction=float(np.clip(base.steer_viscous_friction + c, -2.0, 5.0)))
        cont = ClosedLoop(nominal, CompensatedController(row, cc))(np.array([v_nominal]))
        if np.max(np.linalg.eigvals(cont).real) >= 0:
            return False
        return (loop_growth(_loop(nominal, row, cc, Model(), v_nominal, 1.0, rate_hz, slope=True)) < 0
                and loop_growth(_loop(nominal, row, cc, linear, v_true, 1.0, rate_hz, slope=True)) < 0)
    if not stable(0.0):
        return 0.0
    if stable(high):
        return high
    lo, hi = 0.0, high
    for _ in range(14):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def _row_errors(nominal: Any, row: Any, comp: Compensation | None, model: Model, v_true: float, target: complex,
                amplitudes: Sequence[float], rate_hz: float) -> NDArray[np.float64]:
    """Relative weave error of one row (or the plain design when ``comp`` is None) per steer-rate amplitude."""
    return np.array([abs(discrete_weave(_loop(nominal, row, comp, model, v_true, a, rate_hz), target) - target) / abs(target)
                     for a in amplitudes])


@dataclass(frozen=True)
class _CoulombChoice:
    """The chosen tanh term, the rows that stand its slope, and each row's margin before."""

    compensation: Compensation
    F: NDArray[np.float64]
    G: NDArray[np.float64]
    slope: float
    margins: NDArray[np.float64]
    notes: list[str]


def _choose_coulomb(nominal: Any, comp: Compensation, model: Model, grid: NDArray[np.float64], F0: NDArray[np.float64],
                    G0: NDArray[np.float64], target: NDArray[np.complex128], bode: list[NDArray[np.float64] | None],
                    ridden: NDArray[np.bool_], gated: NDArray[np.bool_], rate_hz: float, amplitude: float,
                    amplitudes: Sequence[float] = FRICTION_AMPLITUDES) -> _CoulombChoice:
    """Width of the tanh term (or none) from the describing function and the rows' margins.

    The law's ``tau_c tanh(deltadot / width)`` has describing function ``N_t(A) <= tau_c / width =
    s`` (its slope at rest) at every steer-rate amplitude A. With the bike's true friction ``tau``
    the net ``N(A) = 4 tau / (pi A) - N_t(A)`` stays above ``-s``; a limit cycle of the net
    friction needs ``-1/N(A)`` on the Nyquist curve of the loop seen by the steer damping, which
    crosses the anti-damping side first at ``1 / m(v)`` (``m``: :func:`fork_rate_margin`). So
    ``s < m(v)`` at every speed the gate holds means no limit cycle for *any* true friction, none
    at all included (a wrong diagnosis), and the gate's linearisation at rest passes; the design
    keeps ``s <= SLOPE_SHARE m(v)``. One width serves the whole table, and ``m`` is smallest where
    the reference barely decays, so a row short of ``s / SLOPE_SHARE`` is re-designed
    (:func:`_design_row` with that anti-damping in its safety residuals) and must reach it.
    Slopes are tried from ``SLOPE_SHARE`` times the largest ridden margin down. One helps when
    at every ridden speed and every amplitude of :data:`FRICTION_AMPLITUDES` the weave error of
    the diagnosed model (friction by its describing function at that amplitude) is no worse
    than the same rows without the tanh, and lower on average; of those that help, the one with
    the lowest mean error is kept (the search stops at the first slope after a helping one that
    does no better than the best so far: a smaller slope cancels less, so past the best the
    error only grows). The largest slope is not always the best: the rows it re-designed for
    its margin lose weave accuracy (a first version kept the first slope that helped; for 0.33 N m
    on the thesis design that was the largest, whose predicted weave error at 2-5 m/s, at the
    steer rates of the bench's pushes, was 0.3-2.2 points above the next one's). If none helps,
    no Coulomb friction is compensated.
    """
    p = model.perturbation
    margins = np.array([fork_rate_margin(nominal, F0[i], G0[i], comp, model, float(v), rate_hz) if gated[i] else np.inf
                        for i, v in enumerate(grid)])
    judged = [i for i in range(grid.size) if ridden[i] and np.isfinite(target[i])]
    v_true = {i: _true_speed(comp, p, float(grid[i])) for i in judged}
    none = replace(comp, coulomb_tau=0.0)
    without = {i: _row_errors(nominal, _Row(F0[i], G0[i]), none, model, v_true[i], complex(target[i]), amplitudes, rate_hz)
               for i in judged}
    score0 = sum(float(np.mean(e)) for e in without.values())
    top = margins[np.isfinite(margins) & ridden & (margins > 0)]
    slopes = SLOPE_SHARE * float(np.max(top)) * 0.8 ** np.arange(12) if top.size else np.zeros(0)
    best: tuple[float, _CoulombChoice] | None = None
    for s in slopes:
        width = comp.coulomb_tau / s
        if not (MIN_COULOMB_WIDTH <= width <= 10.0):
            continue
        trial = replace(comp, coulomb_width=float(width))
        F, G = F0.copy(), G0.copy()
        ok, redone = True, []
        for i in np.flatnonzero(np.isfinite(margins) & (margins < s / SLOPE_SHARE)):
            F[i], G[i] = _design_row(nominal, trial, model, float(grid[i]), F0[i], G0[i], complex(target[i]), bode[i], rate_hz,
                                     amplitude, spare=s / SLOPE_SHARE - s)
            if fork_rate_margin(nominal, F[i], G[i], trial, model, float(grid[i]), rate_hz) < s / SLOPE_SHARE:
                ok = False
                break
            redone.append(float(grid[i]))
        score = 0.0
        for i in judged if ok else []:
            e = _row_errors(nominal, _Row(F[i], G[i]), trial, model, v_true[i], complex(target[i]), amplitudes, rate_hz)
            if np.any(e > without[i] + ERROR_TOLERANCE):
                ok = False
                break
            score += float(np.mean(e))
        if ok and score < score0 - ERROR_TOLERANCE and (best is None or score < best[0]):
            note = (f"tanh width {width:.3g} rad/s: its slope at rest ({s:.3g} N m s/rad) is at most {SLOPE_SHARE:.0%} of every "
                    f"row's fork-rate anti-damping margin, so no true friction (not even none) makes a limit cycle")
            if redone:
                note += f"; rows at {', '.join(f'{v:g}' for v in redone)} m/s re-designed to keep that margin"
            best = (score, _CoulombChoice(trial, F, G, float(s), margins, [note]))
        elif best is not None:
            break
    if best is not None:
        return best[1]
    return _CoulombChoice(none, F0, G0, 0.0, margins,
                          [f"Coulomb friction {p.coulomb:.3g} N m: not compensated (at every tanh slope the loop stands, the "
                           f"predicted weave was worse than without it at some ridden speed, or no better)"])

@dataclass(frozen=True)
class CompensationDesign:
    """A compensated table and what it is predicted to do.

    Attributes
    ----------
    table : GainSchedule
        ``speeds`` (corrected speed), ``F_total``, ``G``.
    compensation : Compensation
    predicted : dict
        ``speeds`` and per speed ``[re, im]`` weaves: ``reference_sil``, ``plain`` (diagnosed model,
        plain table), ``compensated`` (diagnosed model, compensated table); relative errors.
    uncompensable : list of str
        What remains and why, one sentence each.
    notes : list of str
        How each effect was handled.
    """

    table: GainSchedule
    compensation: Compensation
    predicted: dict[str, Any] = field(default_factory=dict)
    uncompensable: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def to_dict(self, source: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The contract's section 5 form plus ``predicted``, ``uncompensable`` and ``notes``."""
        return {"speeds": self.table.speeds.tolist(), "F_total": self.table.F_total.tolist(), "G": self.table.G.tolist(),
                "compensation": self.compensation.to_dict(), "source": dict(source or {}),
                "predicted": self.predicted, "uncompensable": self.uncompensable, "notes": self.notes}


def _target(design: ModelMatching, speeds: NDArray[np.float64]) -> tuple[NDArray[np.complex128], list[NDArray[np.float64] | None]]:
    """Reference + SIL: the weave per speed (NaN where it has none) and the Bode gains (dB, lean rate then fork angle)."""
    ref = reference_loop(design.reference, design.sil)
    grid = np.unique(np.concatenate([np.linspace(0.5, max(8.0, float(speeds.max())), 76), speeds]))
    sweep = eigen_sweep(ref, grid, critical_speeds=False)
    weave = np.array([sweep.modes["weave"][int(np.argmin(np.abs(grid - v)))] for v in speeds])
    bode = []
    for v, w in zip(speeds, weave):
        if not np.isfinite(w):
            bode.append(None)
            continue
        fr = frequency_response(ref, float(v), DESIGN_FREQUENCIES)
        bode.append(np.concatenate([fr.gain_db["lean_rate"], fr.gain_db["fork_angle"]]))
    return weave, bode


def _base_controller(design: ModelMatching, model: Model) -> tuple[Any, list[str]]:
    """Model matching against the corrected plant (re-solved when there are parameter errors)."""
    p = model.perturbation
    if not p.plant_changes:
        return design, []
    true = p.true_plant(design.plant)
    ref = design.reference
    changes = ", ".join(f"{k} = {v:.4g}" for k, v in p.plant_changes.items())
    try:
        solved = solve_reference(true, dict(ref.changed), list(ref.dependent), ref.solve_at)
        return ModelMatching(true, solved, design.sil), [f"parameter errors ({changes}): matching re-solved against the corrected plant"]
    except ValueError as exc:
        return ModelMatching(true, ref, design.sil), [f"parameter errors ({changes}): the matching cannot be re-solved ({exc}); "
                                                      f"the design's reference is matched on the steer row against the corrected plant"]


def _inversions(dm: DiagnosedModel, width: float = 0.05) -> tuple[Compensation, list[str]]:
    p = dm.perturbation
    notes = []
    tau = 0.0
    if p.coulomb > 0:
        tau = COULOMB_FRACTION * p.coulomb
        for e, ci in zip(dm.effects, dm.intervals):
            if e.name == "steer_coulomb_friction" and "tau" in ci:
                tau = min(tau, max(ci["tau"][0], 0.0))
        notes.append(f"Coulomb friction {p.coulomb:.3g} N m: {tau:.3g} N m cancelled (at most {COULOMB_FRACTION:.0%} of the "
                     f"estimate and below its 95 % interval, so the net friction stays dissipative at every amplitude)")
    motor = p.motor_gain if dm.motor_scope == "all" else 1.0
    comp = Compensation(fork_encoder_scale=p.fork_scale, lean_rate_gyro_scale=p.gyro_scale, speed_slope=p.speed_slope,
                        speed_offset=p.speed_offset, motor_torque_gain=motor, steer_viscous_friction=p.viscous,
                        coulomb_tau=tau, coulomb_width=width)
    for name, value, what in (("fork encoder scale", p.fork_scale, 1.0), ("lean-rate gyro scale", p.gyro_scale, 1.0),
                              ("motor torque factor", motor, 1.0)):
        if value != what:
            notes.append(f"{name} {value:.4g}: inverted")
    if (p.speed_slope, p.speed_offset) != (1.0, 0.0):
        notes.append(f"speed sensor {p.speed_slope:.4g} v {p.speed_offset:+.3g} m/s: inverted")
    if p.viscous:
        notes.append(f"viscous friction {p.viscous:.3g} N m s/rad: added back exactly")
    return comp, notes


def design_compensation(design: ModelMatching, dm: DiagnosedModel, *, speeds: ArrayLike | None = None,
                        rate_hz: float = 100.0, amplitude: float = DESIGN_AMPLITUDE, optimise: bool = True) -> CompensationDesign:
    """Design the compensated table of ``design`` for the bike described by ``dm``.

    Parameters
    ----------
    design : ModelMatching
        The nominal plant, the design's reference and the SIL (what the plain table runs).
    dm : DiagnosedModel
    speeds : array_like, optional
        Table grid (corrected speed), m/s; default every 0.25 m/s from the first speed in 1-8 m/s
        at which reference + SIL decays, to 8 m/s.
    rate_hz : float
        Loop rate, Hz.
    amplitude : float
        Steer-rate amplitude for the friction's describing function, rad/s.
    optimise : bool
        Re-design the rows against the sampled loop (step 4); False gives steps 1-3 only.
    """
    if speeds is None:
        # 1-8 m/s every 0.25 m/s, from the first speed at which reference + SIL decays (below it the
        # reference itself is not ridden; the firmware holds the first row's gains there)
        grid = np.arange(1.0, 8.0 + 1e-9, 0.25)
        decays = np.max(np.linalg.eigvals(reference_loop(design.reference, design.sil)(grid)).real, axis=-1) < -RIDDEN_DECAY
        if decays.any():
            grid = grid[int(np.argmax(decays)):]
    else:
        grid = np.asarray(speeds, dtype=float).reshape(-1)
    if grid.size < 2 or np.any(np.diff(grid) <= 0) or grid[0] <= 0:
        raise ValueError("speeds: need at least two increasing positive speeds")
    model = dm.model()
    p = model.perturbation
    nominal = design.plant
    comp, notes = _inversions(dm)
    base, more = _base_controller(design, model)
    notes += more
    F0, G0 = base.gains(grid)
    if dm.motor_scope != "all" and p.motor_gain != 1.0:  # the factor spares the SIL torque: undo it on the rest only
        F_sil = design.sil.feedback(grid)
        F0, G0 = F_sil + (F0 - F_sil) / p.motor_gain, G0 / p.motor_gain
        notes.append(f"motor torque factor {p.motor_gain:.4g} (SIL torque spared): undone in the matching gains")
    table = GainSchedule(grid, F0, G0)
    target, target_bode = _target(design, grid)
    has_weave = np.isfinite(target)
    slowest = np.max(np.linalg.eigvals(reference_loop(design.reference, design.sil)(grid)).real, axis=-1)
    ridden = has_weave & (slowest < -RIDDEN_DECAY)
    gated = has_weave & (slowest < -GATE_DECAY)
    coulomb: _CoulombChoice | None = None
    if comp.coulomb_tau > 0:
        coulomb = _choose_coulomb(nominal, comp, model, grid, F0, G0, target, target_bode, ridden, gated, rate_hz, amplitude)
        comp = coulomb.compensation
        if coulomb.slope == 0:  # fell back: nothing is cancelled
            notes = [n for n in notes if not n.startswith("Coulomb friction")]
        F0, G0 = coulomb.F, coulomb.G
        notes += coulomb.notes
    F, G = F0.copy(), G0.copy()
    if optimise:
        for i, v in enumerate(grid):
            if has_weave[i]:
                F[i], G[i] = _design_row(nominal, comp, model, float(v), F0[i], G0[i], target[i], target_bode[i], rate_hz, amplitude,
                                         spare=coulomb.slope * (1 / SLOPE_SHARE - 1) if coulomb is not None else 0.0)
        if coulomb is not None:
            kept = _prefer_matching_rows(nominal, comp, model, grid, F, G, F0, G0, target, ridden, coulomb, rate_hz)
            if kept:
                notes.append(f"rows at {', '.join(f'{v:g}' for v in kept)} m/s kept as designed by matching: with the "
                             f"friction left over, the re-designed rows' weave was farther from the reference (or their "
                             f"fork-rate margin too short for the tanh slope)")
        ref = reference_loop(design.reference, design.sil)
        reverted = _keep_intervals_stable(nominal, comp, model, grid, F, G, F0, G0,
                                          lambda v: float(np.max(np.linalg.eigvals(ref(np.array([v]))).real)), rate_hz)
        if reverted:
            notes.append(f"rows at {', '.join(f'{v:g}' for v in reverted)} m/s kept as designed by matching: between "
                         f"re-designed rows the interpolated gains lost stability")
    table = GainSchedule(grid, F, G)
    out = CompensationDesign(table, comp, notes=notes)
    predicted = predicted_weaves(design, dm, out, grid[(grid >= 1.5) & (grid <= 6.0)], rate_hz=rate_hz, amplitude=amplitude)
    return CompensationDesign(table, comp, predicted,
                              _uncompensable(design, dm, CompensationDesign(table, comp, predicted), rate_hz, amplitude), notes)



def _prefer_matching_rows(nominal: Any, comp: Compensation, model: Model, grid: NDArray[np.float64], F: NDArray[np.float64],
                          G: NDArray[np.float64], F0: NDArray[np.float64], G0: NDArray[np.float64],
                          target: NDArray[np.complex128], ridden: NDArray[np.bool_], coulomb: _CoulombChoice,
                          rate_hz: float) -> list[float]:
    """With Coulomb friction, keep a row as matching designed it (``F0``, ``G0``) where the
    re-designed one (designed without the friction) has the larger mean weave error over
    :data:`FRICTION_AMPLITUDES` under the diagnosed model, or a fork-rate margin short of the
    tanh slope's share (in place on F, G; returns those speeds)."""
    kept = []
    for i, v in enumerate(grid):
        if np.allclose(F[i], F0[i]) and np.allclose(G[i], G0[i]):
            continue
        short = np.isfinite(coulomb.margins[i]) and coulomb.slope > 0 and \
            fork_rate_margin(nominal, F[i], G[i], comp, model, float(v), rate_hz) < coulomb.slope / SLOPE_SHARE
        if not short and ridden[i] and np.isfinite(target[i]):
            vt = _true_speed(comp, model.perturbation, float(v))
            e_new = _row_errors(nominal, _Row(F[i], G[i]), comp, model, vt, complex(target[i]), FRICTION_AMPLITUDES, rate_hz)
            e_old = _row_errors(nominal, _Row(F0[i], G0[i]), comp, model, vt, complex(target[i]), FRICTION_AMPLITUDES, rate_hz)
            short = float(np.mean(e_new)) > float(np.mean(e_old))
        if short:
            F[i], G[i] = F0[i], G0[i]
            kept.append(float(v))
    return kept

def _keep_intervals_stable(nominal: Any, comp: Compensation, model: Model, grid: NDArray[np.float64], F: NDArray[np.float64],
                           G: NDArray[np.float64], F0: NDArray[np.float64], G0: NDArray[np.float64],
                           slowest: Any, rate_hz: float) -> list[float]:
    """Revert re-designed rows whose interpolation with a neighbour is unstable between them (at
    the quarter points; nominal bike, or the diagnosed model without friction, tanh slope at rest)
    where reference + SIL is stable there (``slowest(v)``: its largest real part, 1/s); returns
    the speeds of the reverted rows (in place on F, G)."""
    linear = Model(replace(model.perturbation, coulomb=0.0), 0.0, model.motor_scope)
    reverted: set[int] = set()
    for _ in range(3):
        bad = []
        for i in range(grid.size - 1):
            if np.allclose(F[i], F0[i]) and np.allclose(F[i + 1], F0[i + 1]):
                continue
            for t in (0.25, 0.5, 0.75):
                mid = (1 - t) * grid[i] + t * grid[i + 1]
                if slowest(mid) >= -0.05:  # the gate's margin: a barely stable reference is not held against a table
                    continue
                row = _Row((1 - t) * F[i] + t * F[i + 1], (1 - t) * G[i] + t * G[i + 1])
                growth = max(loop_growth(_loop(nominal, row, comp, Model(), mid, 1.0, rate_hz, slope=True)),
                             loop_growth(_loop(nominal, row, comp, linear, _true_speed(comp, model.perturbation, mid), 1.0,
                                               rate_hz, slope=True)))
                if growth >= 0:
                    bad += [i, i + 1]
                    break
        if not bad:
            break
        for i in bad:
            F[i], G[i] = F0[i], G0[i]
            reverted.add(i)
    return sorted(float(grid[i]) for i in reverted)


def _true_bode(loop: Any, p: Perturbation) -> NDArray[np.float64]:
    gain, _ = discrete_bode(loop, DESIGN_FREQUENCIES)
    gain = gain - 20 * np.log10(np.array([[p.gyro_scale], [p.fork_scale]]))
    return gain.reshape(-1)


def _design_row(nominal: Any, comp: Compensation, model: Model, v: float, F0: NDArray[np.float64], G0: NDArray[np.float64],
                target: complex, bode: NDArray[np.float64] | None, rate_hz: float, amplitude: float,
                spare: float = 0.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gains of one row (corrected speed ``v``) that bring the sampled loop's weave and Bode gains to the target.

    ``spare`` (N m s/rad): fork-rate anti-damping, beyond the tanh slope, the row must also stand
    (the safety residuals are taken with it added)."""
    p = model.perturbation
    v_true = _true_speed(comp, p, v)
    x0 = np.concatenate([F0, G0[1:]])
    half = 0.5 * np.abs(x0) + 1.0

    # the rows are designed for the bike without its Coulomb friction and without the tanh term:
    # what is left of the friction depends on the amplitude of the motion, and gains tuned to
    # counter it at one amplitude over- or under-correct at every other (the tanh does that part)
    linear = Model(replace(p, coulomb=0.0), 0.0, model.motor_scope)
    comp_linear = replace(comp, coulomb_tau=0.0)
    stand = comp if spare <= 0 else replace(comp, steer_viscous_friction=float(min(comp.steer_viscous_friction + spare, 5.0)))

    def fun(x: NDArray[np.float64]) -> NDArray[np.float64]:
        row = _Row(x[:4], np.array([G0[0], x[4]]))
        loop = _loop(nominal, row, comp_linear, linear, v_true, amplitude, rate_hz)
        lam = discrete_weave(loop, target)
        r = [(lam.real - target.real) / (WEAVE_SCALE * abs(target)), (lam.imag - target.imag) / (WEAVE_SCALE * abs(target))]
        if target.real < 0:
            # never trade stability for a closer weave: neither in the gate's linearisation (no
            # friction, the tanh slope at rest) nor on the nominal bike, in case the diagnosis is wrong
            safe = _loop(nominal, row, stand, model, v_true, amplitude, rate_hz, slope=True)
            plain = _loop(nominal, row, stand, Model(), v, amplitude, rate_hz, slope=True)
            worst = max(loop_growth(loop), loop_growth(safe) + SAFE_DECAY, loop_growth(plain) + SAFE_DECAY)
            r.append(100.0 * (1 + worst) if worst > 0 else 0.0)
        else:
            r.append(0.0)
        res = np.array(r)
        if bode is not None:
            res = np.concatenate([res, (_true_bode(loop, p) - bode) / BODE_SCALE_DB])
        return np.concatenate([res, 0.1 * (x - x0) / half])

    try:
        sol = least_squares(fun, x0, bounds=(x0 - half, x0 + half), x_scale=half / 10, max_nfev=200, xtol=1e-8, ftol=1e-8)
    except (ValueError, np.linalg.LinAlgError):
        return F0, G0
    if np.sum(fun(sol.x) ** 2) >= np.sum(fun(x0) ** 2):
        return F0, G0
    return sol.x[:4], np.array([G0[0], sol.x[4]])


def predicted_weaves(design: ModelMatching, dm: DiagnosedModel, comp_design: CompensationDesign, speeds: ArrayLike, *,
                     rate_hz: float = 100.0, amplitude: float = DESIGN_AMPLITUDE) -> dict[str, Any]:
    """Per true speed: reference + SIL, and the diagnosed model (sampled) with the plain and the compensated table.

    Returns
    -------
    dict
        ``speeds`` (m/s), ``reference_sil``, ``plain``, ``compensated`` (``[re, im]`` 1/s or None),
        ``error_plain``, ``error_compensated`` (``|lambda - lambda_ref| / |lambda_ref|``).
    """
    v = np.asarray(speeds, dtype=float).reshape(-1)
    model = dm.model()
    target, _ = _target(design, v) if v.size else (np.zeros(0, complex), [])
    ctl = TableController(comp_design.table)
    out: dict[str, Any] = {"speeds": v.tolist(), "reference_sil": [], "plain": [], "compensated": [],
                           "error_plain": [], "error_compensated": []}
    for vi, t in zip(v, target):
        if not np.isfinite(t):
            for k in ("reference_sil", "plain", "compensated", "error_plain", "error_compensated"):
                out[k].append(None)
            continue
        plain = discrete_weave(_loop(design.plant, design, None, model, float(vi), amplitude, rate_hz), t)
        comp_loop = _loop(design.plant, ctl, comp_design.compensation, model, float(vi), amplitude, rate_hz)
        comp = discrete_weave(comp_loop, t)
        out["reference_sil"].append([float(t.real), float(t.imag)])
        out["plain"].append([plain.real, plain.imag])
        out["compensated"].append([comp.real, comp.imag])
        out["error_plain"].append(float(abs(plain - t) / abs(t)))
        out["error_compensated"].append(float(abs(comp - t) / abs(t)))
    return out


#: the effects no static map inverts, and why
_WHY = {
    "control_delay": "no gain can act before the command is computed; the rows were re-designed against the delayed sampled loop",
    "tire_lateral_slip": "it adds states the firmware does not measure, so it cannot be cancelled, only designed for",
    "steer_coulomb_friction": "only part of it is cancelled (limit-cycle margin, and the tanh slope the loop must stand at "
                              "rest); the rest acts like damping that grows as the steer motion gets smaller, so the weave "
                              "depends on the push's size",
    "parameter_error": "the lean row of the bike cannot be changed by steer torque; where it differs from the reference's, "
                       "the weave is matched as closely as the gains allow",
}


def _uncompensable(design: ModelMatching, dm: DiagnosedModel, result: CompensationDesign, rate_hz: float,
                   amplitude: float) -> list[str]:
    """One sentence per effect that is not inverted: why, with the remaining weave error (the rows
    were designed for all effects together, so the error is not split between them)."""
    errs = [(e, v) for e, v in zip(result.predicted.get("error_compensated", []), result.predicted.get("speeds", [])) if e is not None]
    if not errs:
        return []
    worst, at = max(errs)
    out = []
    model = dm.model()
    for effect in dm.effects:
        if effect.name not in _WHY:
            continue
        values = ", ".join(f"{k} {v:.4g}" for k, v in effect.parameters.items())
        extra = ""
        if effect.name == "steer_coulomb_friction" and result.compensation.coulomb_tau == 0:
            out.append(f"{effect.name} ({values}): not compensated: at every tanh slope the loop stands at rest, the "
                       f"predicted weave was no closer to the reference than without it at some ridden speed and steer-rate "
                       f"amplitude; largest remaining weave error {100 * worst:.1f} % (at {at:g} m/s)")
            continue
        if effect.name == "steer_coulomb_friction":
            net = _friction_residual(model, result.compensation, amplitude)
            extra = (f" (with {result.compensation.coulomb_tau:.3g} N m cancelled, the rest acts at {amplitude:g} rad/s steer "
                     f"rate like {net:.3g} N m s/rad of damping)")
        out.append(f"{effect.name} ({values}): {_WHY[effect.name]}{extra}; largest remaining weave error "
                   f"{100 * worst:.1f} % (at {at:g} m/s)")
    return out
