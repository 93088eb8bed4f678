"""Predictions of every observation for a hypothesis, like for like with the recordings.

For each condition (controller, speed, and frequency for Bode) the sampled loop of
:mod:`refbike.diagnosis.discrete` gives the weave eigenvalue and the Bode gains. The weave is
then passed through the same estimator as the recordings: the loop's own impulse response is
fitted with :func:`refbike.trials.weave_fit.fit_weave` over a window of the recordings' length,
starting at the first lean-rate peak, and the estimator's bias (fit minus eigenvalue) is added to
the eigenvalue. The bias is recomputed when asked (it changes slowly with the hypothesis), which
keeps a fit cheap and still like for like.
"""

from __future__ import annotations

import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from refbike.dynamics.controllers import Controller
from refbike.dynamics.modes import eigen_sweep
from refbike.dynamics.parameters import ParameterSet
from refbike.trials.frequency_response import gain_phase, sine_design  # the recordings' sine fit
from refbike.trials.weave_fit import TOO_UNCERTAIN, fit_model_weave, fit_weave

from .discrete import discrete_bode, discrete_weave, forced_response, free_response, lean_rate_rows, observed_start, sampled_loop
from .discrete_stack import sampled_loops, stacked_bode, stacked_weaves
from .observations import Observations, wrap_deg
from .perturbation import EffectLoop, Perturbation

__all__ = ["CachedController", "Setting", "Model", "Prediction", "predict", "estimator_bias", "error_measures",
           "phase_residuals"]


class CachedController:
    """A controller whose gains are memoised by speed (model matching re-solves per speed).

    Model matching's own gains are smooth in speed, but re-solving the reference costs
    milliseconds per new speed, and a speed-calibration fit asks for new speeds all the time.
    So they are solved once on a grid of ``GRID`` m/s and interpolated (cubic Lagrange on the
    four nearest nodes: about 1e-9 relative error); the SIL part, which has a kink at its
    switching speed, is always evaluated exactly.
    """

    #: node spacing of the interpolated matching gains, m/s
    GRID = 0.02

    def __init__(self, controller: Controller) -> None:
        self.controller = controller
        self.sil = getattr(controller, "sil", None)
        self._cache: dict[tuple[float, ...], tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
        self._smooth = callable(getattr(controller, "matching", None)) and self.sil is not None
        self._nodes: dict[int, NDArray[np.float64]] = {}

    def gains(self, speeds: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        v = np.asarray(speeds, dtype=float).reshape(-1)
        key = tuple(np.round(v, 12).tolist())
        if key not in self._cache:
            if len(self._cache) > 4096:
                self._cache.clear()
            if self._smooth and np.all(v > 4 * self.GRID):
                F, G = self._interpolated(v)
            else:
                F, G = self.controller.gains(v)
            self._cache[key] = (F, G)
        F, G = self._cache[key]
        return F.copy(), G.copy()

    def _interpolated(self, v: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        h = self.GRID
        first = np.floor(v / h).astype(int) - 1  # nodes first .. first + 3 bracket v
        need = sorted({int(i) + j for i in first for j in range(4)} - set(self._nodes))
        if need:
            F, G = self.controller.matching(np.array(need, dtype=float) * h)  # type: ignore[attr-defined]
            for i, f, g in zip(need, F, G):
                self._nodes[i] = np.concatenate([f, g])
        t = v / h - first  # in [1, 2)
        weights = [(t - 1) * (t - 2) * (t - 3) / -6, t * (t - 2) * (t - 3) / 2, t * (t - 1) * (t - 3) / -2,
                   t * (t - 1) * (t - 2) / 6]
        rows = sum(w[:, None] * np.array([self._nodes[int(i) + j] for i in first]) for j, w in enumerate(weights))
        F_mm, G = rows[:, :4], rows[:, 4:]
        return F_mm + G[:, 1:2] * self.sil.feedback(v), G  # type: ignore[union-attr]


@dataclass(frozen=True)
class Setting:
    """The experiment's fixed facts: nominal plant, controllers as designed, loop rate."""

    nominal: ParameterSet
    controllers: Mapping[str, Controller]
    rate_hz: float = 100.0
    #: the controller's fork rate: the thesis firmware differentiates the measured fork angle
    fork_rate: str = "backward_difference"
    #: memo of the continuous weaves that seed the sampled loop's (see ``_continuous_weave``)
    weave_seeds: dict[tuple[Any, ...], dict[float, complex]] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        cached = {k: c if isinstance(c, CachedController) else CachedController(c) for k, c in self.controllers.items()}
        object.__setattr__(self, "controllers", cached)

    def __reduce__(self) -> tuple[Any, ...]:
        # the facts only, not the memos: a copy sent to a Dask worker starts with empty ones (and
        # is not read while a task on the sending worker still fills them)
        plain = {k: c.controller for k, c in self.controllers.items()}  # type: ignore[attr-defined]
        return (Setting, (self.nominal, plain, self.rate_hz, self.fork_rate))


@dataclass(frozen=True)
class Model:
    """One hypothesis made concrete: a perturbation, Coulomb friction and the motor's scope."""

    perturbation: Perturbation = field(default_factory=Perturbation)
    coulomb: float = 0.0
    motor_scope: str = "all"


@dataclass(frozen=True)
class Prediction:
    """Predicted values aligned with the observations (weave: sigma, omega 1/s; Bode: lean-rate and
    fork-angle gains dB and phases deg; logged speed m/s)."""

    sigma: NDArray[np.float64]
    omega: NDArray[np.float64]
    lean_rate_db: NDArray[np.float64]
    fork_angle_db: NDArray[np.float64]
    speed_logged: NDArray[np.float64]
    lean_rate_deg: NDArray[np.float64] = field(default_factory=lambda: np.empty(0))
    fork_angle_deg: NDArray[np.float64] = field(default_factory=lambda: np.empty(0))


def phase_residuals(obs: Observations, pred: Prediction) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """Measured minus predicted Bode phases (lean rate, fork angle), wrapped to [-180, 180) deg;
    NaN where a window has no measured phase. None when the prediction carries no phases."""
    if not obs.bode or pred.lean_rate_deg.size != len(obs.bode):
        return None
    lean = wrap_deg(obs.values["lean_rate_deg"] - pred.lean_rate_deg)
    fork = wrap_deg(obs.values["fork_angle_deg"] - pred.fork_angle_deg)
    return lean, fork


#: memo of each observation set's groupings and record arrays, by identity (a fit predicts the
#: same observations thousands of times). An entry lives as long as its observations (a weak
#: reference drops it), so the memo neither keeps records alive nor meets a reused id.
_LAYOUTS: dict[int, tuple[weakref.ref[Observations], dict[Any, Any]]] = {}


def _layout(obs: Observations) -> dict[Any, Any]:
    """The memo of ``obs``'s groupings (conditions, Bode groups, mean amplitudes) and arrays."""
    key = id(obs)
    hit = _LAYOUTS.get(key)
    if hit is None or hit[0]() is not obs:
        hit = _LAYOUTS[key] = (weakref.ref(obs, lambda _, key=key: _LAYOUTS.pop(key, None)), {})
    return hit[1]


def _array(obs: Observations, record: tuple[float, ...]) -> NDArray[np.float64]:
    """A record of one of ``obs``'s observations as a float array (read-only, converted once)."""
    memo = _layout(obs)
    key = ("array", id(record))  # the record lives as long as obs, and so does this entry
    arr = memo.get(key)
    if arr is None:
        arr = memo[key] = np.asarray(record, dtype=float)
        arr.flags.writeable = False
    return arr  # type: ignore[no-any-return]


def _conditions(obs: Observations) -> tuple[dict[tuple[str, float], list[int]], dict[tuple[str, float, float], list[int]]]:
    """Observation indices per weave condition (controller, speed) and per Bode condition (and
    frequency, Hz to 3 decimals); memoised per observation set, not to be modified."""
    memo = _layout(obs)
    if "conditions" not in memo:
        memo["conditions"] = _grouped_conditions(obs)
    return memo["conditions"]  # type: ignore[no-any-return]


def _grouped_conditions(obs: Observations) -> tuple[dict[tuple[str, float], list[int]], dict[tuple[str, float, float], list[int]]]:
    weave: dict[tuple[str, float], list[int]] = {}
    for i, o in enumerate(obs.weave):
        weave.setdefault((o.controller, o.speed), []).append(i)
    bode: dict[tuple[str, float, float], list[int]] = {}
    for i, o in enumerate(obs.bode):
        bode.setdefault((o.controller, o.speed, round(o.frequency_hz, 3)), []).append(i)
    return weave, bode


def _equivalent_viscous(coulomb: float, amplitude: float) -> float:
    """Describing function of Coulomb friction at steer-rate amplitude ``amplitude`` (rad/s)."""
    if coulomb <= 0:
        return 0.0
    return 4.0 * coulomb / (np.pi * max(amplitude, 1e-3))


def _condition_loop(setting: Setting, model: Model, controller: str, speed: float, amplitudes: Sequence[float]) -> Any:
    """The sampled loop of one condition; Coulomb friction enters at the mean steer-rate amplitude."""
    amp = float(np.mean(amplitudes))
    return sampled_loop(setting.nominal, setting.controllers[controller], speed, model.perturbation,
                        extra_viscous=_equivalent_viscous(model.coulomb, amp), motor_scope=model.motor_scope,
                        rate_hz=setting.rate_hz, fork_rate=setting.fork_rate)


def _rounded(x: float) -> float:
    return float(f"{x:.3g}")


def _continuous_weave(setting: Setting, model: Model, controller: str, speeds: Sequence[float]) -> dict[float, complex]:
    """The continuous loop's weave per speed: the seed for picking the sampled loop's weave.

    Tyre slip is left out here (the Whipple loop's weave is near the slipping one's, and the
    tyre modes are far from it). A seed only has to be nearer the weave than any other mode,
    so models that agree to 3 significant digits (a Jacobian's steps) share one.
    """
    p = model.perturbation
    key = (controller, tuple(speeds), model.motor_scope, _rounded(model.coulomb),
           tuple((k, _rounded(v)) for k, v in sorted(p.plant_changes.items())),
           *(_rounded(getattr(p, f)) for f in ("viscous", "motor_gain", "fork_scale", "gyro_scale", "speed_slope",
                                                "speed_offset", "delay")))
    seeds = setting.weave_seeds
    hit = seeds.get(key)
    if hit is None:
        if len(seeds) > 2048:
            seeds.clear()
        hit = seeds[key] = _weave_seeds(setting, model, controller, speeds)
    return hit


def _weave_seeds(setting: Setting, model: Model, controller: str, speeds: Sequence[float]) -> dict[float, complex]:
    loop = EffectLoop(setting.nominal, setting.controllers[controller], replace(model.perturbation, tyre=None))
    grid = np.unique(np.concatenate([np.linspace(min(speeds), max(speeds), 2), np.asarray(speeds, dtype=float)]))
    sweep = eigen_sweep(loop, grid if grid.size > 1 else np.array([grid[0] - 0.1, grid[0]]), critical_speeds=False)
    out = {}
    for v in speeds:
        z = sweep.modes["weave"][int(np.argmin(np.abs(sweep.speeds - v)))]
        out[v] = complex(z) if np.isfinite(z) else complex(-1.0, 6.0)
    return out


def estimator_bias(setting: Setting, model: Model, obs: Observations, method: str = "default",
                   per_condition: int = 3) -> NDArray[np.complex128]:
    """Estimator bias per weave observation: fit of the model's own response minus its eigenvalue.

    The model's free response starts from the state the bike logged at the window's first row
    (sensor scales removed, the previous fork command in the delay line) and runs for the
    window's length; it is fitted with the recordings' estimator. So the prediction sees the same
    mix of modes, window and estimator as the recording.

    The Bode gains get the same treatment: the loop is driven from rest by the trial's own
    measured hand torque and the window's gains are taken with the recordings' sine fit, so a
    window that still holds a start transient, or a hand torque that is not a clean sine, is
    predicted as it was measured; the bias is that minus the steady-state gain.

    Returns
    -------
    ndarray, shape (n_weave + 2 n_bode,), complex
        Per weave observation the sigma and omega bias (1/s); then per Bode observation the
        lean-rate and fork-angle gain bias (dB) as real and imaginary parts; then the same for
        the phases (deg). 0 where the model's response could not be fitted or the observation
        carries no input record.
    """
    weave_cond, _ = _conditions(obs)
    bias = np.zeros(len(obs.weave), dtype=complex)
    p = model.perturbation
    for ctl in {c for c, _ in weave_cond}:
        speeds = sorted(v for c, v in weave_cond if c == ctl)
        near = _continuous_weave(setting, model, ctl, speeds)
        for v in speeds:
            idx = weave_cond[(ctl, v)]
            loop = _condition_loop(setting, model, ctl, v, [obs.weave[i].fork_rate_amplitude for i in idx])
            lam = discrete_weave(loop, near[v])
            nx = loop.n_plant
            hidden = nx > 4  # the log lacks the tyre states: observe them from each window
            # without hidden states, a few representative windows per condition (first, middle,
            # last): the bias varies little between pushes. With them, every window: the ringing
            # a push leaves in the tyre modes differs from push to push.
            picks = idx if hidden or len(idx) <= per_condition else \
                [idx[int(round(k))] for k in np.linspace(0, len(idx) - 1, per_condition)]
            found: dict[int, complex] = {}
            # the lean rate k samples after any start state: one product per window below
            rows = lean_rate_rows(loop, max(max(obs.weave[i].window_rows, len(obs.weave[i].lean_rate)) for i in picks))
            for i in picks:
                o = obs.weave[i]
                x4 = np.asarray(o.start_state) / p.sensor_scale
                slots = loop.M.shape[0] - nx - int(setting.fork_rate == "backward_difference")
                z = np.concatenate([x4, np.zeros(nx - 4), np.full(slots, p.motor_gain * o.previous_command)])
                if setting.fork_rate == "backward_difference":  # the previous fork angle, from the logged difference
                    z = np.append(z, x4[1] - x4[3] / setting.rate_hz)
                # the fork rate from the window itself (the log's is a backward difference: half
                # a sample late and noisy), and the tyre states, which the log lacks
                z = observed_start(loop, z, [3, *range(4, nx)], _array(obs, o.lean_rate), rows)
                q = free_response(loop, z, o.window_rows, rows)
                t = np.arange(q.size) / setting.rate_hz
                if method == "default":  # the same fit and refusals, without the intervals' statistics
                    fast = fit_model_weave(t, q, _weave_start(t, q, lam))
                    usable, sigma, omega = fast.usable, fast.sigma, fast.omega
                else:
                    fit = fit_weave(t, q, method=method)
                    usable, sigma, omega = _usable(fit), fit.sigma, fit.omega
                if usable:
                    found[i] = complex(sigma - lam.real, omega - lam.imag)
            mean = np.mean(list(found.values())) if found else 0j
            bias[idx] = [found.get(i, mean) for i in idx] if hidden else mean
    return np.concatenate([bias, _bode_bias(setting, model, obs)])


def _weave_start(t: NDArray[np.float64], q: NDArray[np.float64], lam: complex) -> NDArray[np.float64]:
    """Start of the estimator's fit of a model response: the model's own weave eigenvalue, which
    the fit lands near (it differs by the bias), with the linear weights that fit best there. The
    recordings' start is found by a grid search over the data; for a noise-free model response
    the eigenvalue is a better start and saves that search."""
    e = np.exp(lam.real * t)
    basis = np.column_stack([np.ones_like(t), e * np.sin(lam.imag * t), e * np.cos(lam.imag * t)])
    coef, *_ = np.linalg.lstsq(basis, q, rcond=None)
    return np.array([lam.real, lam.imag, *coef])


def _usable(fit: Any) -> bool:
    """Whether the estimator's fit of a model response stands for what it would report.

    The acceptance rules that judge a recording's fit by its confidence intervals do not apply
    to a noise-free model response: there the interval measures only how far the response is
    from one damped sine (other modes in the window), and the fit itself is the estimate the
    same window of a recording would give. Every other reason (no oscillation, a bound reached,
    too short a window) still refuses it.
    """
    return bool(fit.accepted or (fit.reasons and all(TOO_UNCERTAIN in r for r in fit.reasons)
                                 and np.isfinite(fit.sigma) and np.isfinite(fit.omega)))


def _bode_groups(model: Model, obs: Observations) -> dict[tuple[str, float, float], list[int]]:
    """Bode observations per loop: controller, speed, and (with Coulomb friction, whose
    equivalent damping differs per window) the window's steer-rate amplitude. Memoised per
    observation set, not to be modified."""
    memo = _layout(obs)
    key = ("bode_groups", model.coulomb > 0)
    if key not in memo:
        groups: dict[tuple[str, float, float], list[int]] = {}
        for i, o in enumerate(obs.bode):
            amp_key = round(o.fork_rate_amplitude, 6) if model.coulomb > 0 else 0.0
            groups.setdefault((o.controller, o.speed, amp_key), []).append(i)
        memo[key] = groups
    return memo[key]  # type: ignore[no-any-return]


def _bode_bias(setting: Setting, model: Model, obs: Observations) -> NDArray[np.complex128]:
    """Window gains (dB) and phases (deg) of the model driven by the recorded hand torque minus
    its steady-state ones: shape (2 n_bode,), gains first, lean as real and fork as imaginary part."""
    nb = len(obs.bode)
    out = np.zeros(2 * nb, dtype=complex)
    for (ctl, v, amp), idx in _bode_groups(model, obs).items():
        loop = _condition_loop(setting, model, ctl, v, [amp])
        steady, steady_deg = discrete_bode(loop, [obs.bode[i].frequency_hz for i in idx])
        usable = [(j, i) for j, i in enumerate(idx)
                  if len(obs.bode[i].hand_torque) >= obs.bode[i].window[1] and obs.bode[i].window[1] - obs.bode[i].window[0] >= 10]
        responses = forced_response(loop, [_array(obs, obs.bode[i].hand_torque) for _, i in usable])
        for (j, i), y in zip(usable, responses):
            o = obs.bode[i]
            a, b = o.window
            (lean_db, lean_deg), (fork_db, fork_deg) = _window_responses(
                _sine_rows(a, b, setting.rate_hz, o.frequency_hz), _array(obs, o.hand_torque)[a:b], y[:, a:b])
            if np.isfinite(lean_db) and np.isfinite(fork_db):
                out[i] = complex(lean_db - steady[0, j], fork_db - steady[1, j])
                out[nb + i] = complex(wrap_deg(lean_deg - steady_deg[0, j]), wrap_deg(fork_deg - steady_deg[1, j]))
    return out


#: memo of :func:`_sine_rows` by window and frequency
_SINE_ROWS: dict[tuple[int, int, float, float], NDArray[np.float64]] = {}


def _sine_rows(a: int, b: int, rate_hz: float, frequency_hz: float) -> NDArray[np.float64]:
    """The rows giving the cosine and sine weights of the recordings' sine fit
    (:func:`refbike.trials.frequency_response.sine_amplitude`: offset, drift and the sinusoid
    over samples ``a..b-1``) from a signal: that fit is linear in the signal, so each window's
    pseudo-inverse is computed once. Shape (2, b - a)."""
    key = (a, b, float(rate_hz), float(frequency_hz))
    hit = _SINE_ROWS.get(key)
    if hit is None:
        if len(_SINE_ROWS) > 1024:  # an experiment has a few hundred Bode windows at most
            _SINE_ROWS.clear()
        hit = _SINE_ROWS[key] = np.linalg.pinv(sine_design(np.arange(a, b) / rate_hz, frequency_hz))[2:]
    return hit


def _window_responses(rows: NDArray[np.float64], u: NDArray[np.float64], y: NDArray[np.float64]) -> list[tuple[float, float]]:
    """Gain (dB) and phase (deg) over input ``u`` of each output row of ``y`` in one window, as
    :func:`refbike.trials.frequency_response.sine_fit_response` gives them (``rows`` from
    :func:`_sine_rows`); -inf dB where an output has no component at the frequency."""
    weights = rows @ np.vstack([u, y]).T  # (2, 1 + outputs): cosine and sine weight per signal
    pu = complex(weights[0, 0], -weights[1, 0])
    return [gain_phase(complex(weights[0, k], -weights[1, k]) / pu) for k in range(1, weights.shape[1])]


def _stacked_predictions(setting: Setting, model: Model, obs: Observations, ctl: str,
                         weave_cond: dict[tuple[str, float], list[int]], bode_groups: dict[tuple[str, float, float], list[int]],
                         out: dict[str, NDArray[np.float64]]) -> None:
    """Every condition of controller ``ctl`` as one stack of sampled loops: weave eigenvalues and
    Bode gains and phases written into ``out`` at the observations' indices."""
    speeds = sorted(v for c, v in weave_cond if c == ctl)
    groups = [(key, idx) for key, idx in bode_groups.items() if key[0] == ctl]
    memo = _layout(obs)
    if ("amplitudes", ctl) not in memo:
        memo[("amplitudes", ctl)] = [float(np.mean([obs.weave[i].fork_rate_amplitude for i in weave_cond[(ctl, v)]]))
                                     for v in speeds]
    amps = memo[("amplitudes", ctl)]
    loops = sampled_loops(setting.nominal, setting.controllers[ctl], speeds + [key[1] for key, _ in groups],
                          model.perturbation, extra_viscous=[_equivalent_viscous(model.coulomb, a) for a in amps + [key[2] for key, _ in groups]],
                          motor_scope=model.motor_scope, rate_hz=setting.rate_hz, fork_rate=setting.fork_rate)
    if speeds:
        near = _continuous_weave(setting, model, ctl, speeds)
        lam = stacked_weaves(loops, range(len(speeds)), [near[v] for v in speeds])
        for v, z in zip(speeds, lam):
            out["sigma"][weave_cond[(ctl, v)]] = z.real
            out["omega"][weave_cond[(ctl, v)]] = z.imag
    if groups:
        which = [len(speeds) + j for j, (_, idx) in enumerate(groups) for _ in idx]
        rows = [i for _, idx in groups for i in idx]
        gain, phase = stacked_bode(loops, which, [obs.bode[i].frequency_hz for i in rows])
        out["lean"][rows], out["fork"][rows] = gain
        out["lean_deg"][rows], out["fork_deg"][rows] = phase


def predict(setting: Setting, model: Model, obs: Observations, bias: NDArray[np.complex128] | None = None) -> Prediction:
    """Predict every observation under ``model`` (``bias`` from :func:`estimator_bias`, or none)."""
    weave_cond, _ = _conditions(obs)
    bode_groups = _bode_groups(model, obs)
    nw, nb = len(obs.weave), len(obs.bode)
    out = {"sigma": np.empty(nw), "omega": np.empty(nw), "lean": np.empty(nb), "fork": np.empty(nb),
           "lean_deg": np.empty(nb), "fork_deg": np.empty(nb)}
    for ctl in sorted({c for c, _ in weave_cond} | {key[0] for key in bode_groups}):
        _stacked_predictions(setting, model, obs, ctl, weave_cond, bode_groups, out)
    sigma, omega = out["sigma"], out["omega"]
    lean, fork, lean_deg, fork_deg = out["lean"], out["fork"], out["lean_deg"], out["fork_deg"]
    if bias is not None:
        sigma = sigma + bias[:nw].real
        omega = omega + bias[:nw].imag
        if bias.size >= nw + nb and nb:
            lean = lean + bias[nw:nw + nb].real
            fork = fork + bias[nw:nw + nb].imag
        if bias.size == nw + 2 * nb and nb:
            lean_deg = wrap_deg(lean_deg + bias[nw + nb:].real)
            fork_deg = wrap_deg(fork_deg + bias[nw + nb:].imag)
    speed_logged = model.perturbation.measured_speed(obs.speed_true)
    return Prediction(sigma, omega, lean, fork, np.asarray(speed_logged, dtype=float), lean_deg, fork_deg)


def error_measures(obs: Observations, pred: Prediction) -> dict[str, float]:
    """The contract's ``fit`` block: mean absolute weave error (rad/s) and Bode error (dB) per controller."""
    out: dict[str, Any] = {}
    for ctl in ("sil", "mm"):
        w = [i for i, o in enumerate(obs.weave) if o.controller == ctl]
        b = [i for i, o in enumerate(obs.bode) if o.controller == ctl]
        if w:
            errs = np.concatenate([np.abs([obs.weave[i].sigma for i in w] - pred.sigma[w]),
                                   np.abs([obs.weave[i].omega for i in w] - pred.omega[w])])
            out[f"weave_{ctl}"] = float(np.mean(errs))
        if b:
            errs = np.concatenate([np.abs([obs.bode[i].lean_rate_db for i in b] - pred.lean_rate_db[b]),
                                   np.abs([obs.bode[i].fork_angle_db for i in b] - pred.fork_angle_db[b])])
            out[f"bode_{ctl}_db"] = float(np.mean(errs))
    return out
