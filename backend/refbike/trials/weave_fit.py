"""Weave identification: fit q(t) = c1 + exp(sigma t) (c2 sin(omega t) + c3 cos(omega t)).

``sigma + i omega`` (rad/s) is the weave eigenvalue (Kooijman's method, thesis section 3-3).
Two estimators, both on plain arrays so simulated and recorded responses are treated alike:

- ``method="default"``: initial guesses from the data (zero crossings, envelope, a coarse
  variable-projection grid), bounded trust-region least squares, 95 % intervals widened for
  correlated residuals, and refusal (``accepted=False`` plus the reasons) when the model does not
  describe the data.
- ``method="thesis"``: the thesis's own procedure (unbounded Levenberg-Marquardt
  ``scipy.optimize.curve_fit`` from a fixed start, t = 0 at the window start, raw lean rate), so
  its numbers can be reproduced; same quality checks, intervals from ``curve_fit``'s covariance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize, stats

from .errors import FitRefused

__all__ = ["WeaveFit", "fit_weave", "ModelWeaveFit", "fit_model_weave", "weave_model", "THESIS_P0", "METHODS", "TOO_UNCERTAIN"]

METHODS = ("default", "thesis")
#: start of the thesis's fits as (sigma, omega, c1, c2, c3); its scripts used values close to these
THESIS_P0: tuple[float, float, float, float, float] = (-2.0, 8.0, 0.0, 1.0, 1.0)
SIGMA_BOUNDS = (-30.0, 15.0)   # rad/s
OMEGA_BOUNDS = (0.5, 40.0)     # rad/s
MIN_R_SQUARED = 0.8
#: the words every refusal for a too-wide interval carries (the only refusals that judge the noise)
TOO_UNCERTAIN = "is too uncertain"
#: :func:`fit_model_weave` stops when a step moves sigma and omega by less than this share
MODEL_XTOL = 1e-8
MAX_MODEL_STEPS = 100


def weave_model(t: ArrayLike, sigma: float, omega: float, c1: float, c2: float, c3: float) -> NDArray[np.float64]:
    """q(t) = c1 + exp(sigma t) (c2 sin(omega t) + c3 cos(omega t)); t in s, sigma and omega in rad/s."""
    t = np.asarray(t, dtype=float)
    return c1 + np.exp(sigma * t) * (c2 * np.sin(omega * t) + c3 * np.cos(omega * t))


def _jacobian(t: NDArray[np.float64], p: NDArray[np.float64]) -> NDArray[np.float64]:
    sigma, omega, _c1, c2, c3 = p
    e, s, c = np.exp(sigma * t), np.sin(omega * t), np.cos(omega * t)
    osc = e * (c2 * s + c3 * c)
    return np.column_stack([t * osc, t * e * (c2 * c - c3 * s), np.ones_like(t), e * s, e * c])


@dataclass(frozen=True)
class WeaveFit:
    """Result of a weave fit.

    Attributes
    ----------
    sigma, omega : float
        Real and imaginary part of the eigenvalue, rad/s.
    c1, c2, c3 : float
        Offset and sine/cosine weights, in the unit of the fitted signal.
    ci95_sigma, ci95_omega : tuple of float
        95 % confidence intervals, rad/s.
    r_squared : float
        Share of the window's variance the model explains.
    nrmse : float
        Residual RMS over the signal's RMS about its mean.
    accepted : bool
        False when the fit does not describe the data; ``reasons`` says why.
    reasons : tuple of str
    method : str
    n_samples : int
    """

    sigma: float
    omega: float
    c1: float
    c2: float
    c3: float
    ci95_sigma: tuple[float, float]
    ci95_omega: tuple[float, float]
    r_squared: float
    nrmse: float
    accepted: bool
    reasons: tuple[str, ...] = ()
    method: str = "default"
    n_samples: int = 0
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    @property
    def eigenvalue(self) -> complex:
        """sigma + i omega, rad/s."""
        return complex(self.sigma, self.omega)

    def require_accepted(self) -> WeaveFit:
        """Return self, or raise :class:`FitRefused` with the reasons."""
        if not self.accepted:
            raise FitRefused("weave fit refused: " + "; ".join(self.reasons))
        return self

    def as_dict(self) -> dict[str, Any]:
        """JSON-able dict."""
        return {"sigma": self.sigma, "omega": self.omega, "ci95": {"sigma": list(self.ci95_sigma),
                "omega": list(self.ci95_omega)}, "quality": {"r_squared": self.r_squared, "nrmse": self.nrmse},
                "accepted": self.accepted, "reasons": list(self.reasons), "method": self.method,
                "c": [self.c1, self.c2, self.c3]}


def _linear_coefficients(t: NDArray[np.float64], q: NDArray[np.float64], sigma: NDArray[np.float64],
                         omega: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """For each (sigma, omega) pair: best (c1, c2, c3) and the residual sum of squares (batched)."""
    e = np.exp(sigma[:, None] * t[None, :])
    basis = np.stack([np.ones_like(e), e * np.sin(omega[:, None] * t), e * np.cos(omega[:, None] * t)], axis=2)
    bt = basis.transpose(0, 2, 1)
    gram = bt @ basis + 1e-12 * np.eye(3)
    rhs = bt @ q
    coef = np.linalg.solve(gram, rhs[..., None])[..., 0]
    # at the least-squares optimum the residual sum of squares is q'q - rhs'coef
    return coef, np.maximum(float(q @ q) - np.einsum("ki,ki->k", rhs, coef), 0.0)


def _initial_guess(t: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Guess (sigma, omega, c1, c2, c3) from the data: zero crossings, envelope, then a coarse grid."""
    n = t.size
    dt = float(t[1] - t[0])
    centred = q - np.mean(q)
    signs = np.signbit(centred)
    crossings = np.flatnonzero(signs[1:] != signs[:-1])
    if crossings.size >= 2:
        half_period = float(np.mean(np.diff(crossings))) * dt
        omega0 = math.pi / max(half_period, 2 * dt)
    else:
        spectrum = np.abs(np.fft.rfft(centred, n=8 * n))
        freqs = np.fft.rfftfreq(8 * n, dt) * 2 * math.pi
        spectrum[freqs < OMEGA_BOUNDS[0]] = 0
        omega0 = float(freqs[int(np.argmax(spectrum))]) or 6.0
    omega0 = float(np.clip(omega0, OMEGA_BOUNDS[0] * 1.5, OMEGA_BOUNDS[1] / 1.5))
    sigmas = np.linspace(-10.0, 3.0, 27)
    omegas = omega0 * np.linspace(0.6, 1.5, 19)
    sg, og = np.meshgrid(sigmas, omegas, indexing="ij")
    coef, ssr = _linear_coefficients(t, q, sg.ravel(), og.ravel())
    k = int(np.argmin(ssr))
    return np.array([sg.ravel()[k], og.ravel()[k], *coef[k]])


def _lag1_autocorrelation(r: NDArray[np.float64]) -> float:
    r = r - r.mean()
    den = float(r @ r)
    return float(r[1:] @ r[:-1]) / den if den > 0 else 0.0


def _check(p: NDArray[np.float64], ci_sigma: tuple[float, float], ci_omega: tuple[float, float], r2: float,
           duration: float, noise: float, method: str) -> list[str]:
    reasons = _shape_reasons(p, r2, duration, noise, method)
    if not np.all(np.isfinite(p)):
        return reasons
    sigma, omega = p[0], p[1]
    if not all(map(math.isfinite, ci_sigma + ci_omega)):
        reasons.append("the parameters are not identifiable from this window (singular covariance)")
    else:
        if (ci_omega[1] - ci_omega[0]) / 2 > 0.25 * abs(omega):
            reasons.append(f"omega {TOO_UNCERTAIN} (95 % CI {ci_omega[0]:.2f} to {ci_omega[1]:.2f} rad/s)")
        if (ci_sigma[1] - ci_sigma[0]) / 2 > max(1.5, 0.5 * abs(sigma)):
            reasons.append(f"sigma {TOO_UNCERTAIN} (95 % CI {ci_sigma[0]:.2f} to {ci_sigma[1]:.2f} rad/s)")
    return reasons


def _shape_reasons(p: NDArray[np.float64], r2: float, duration: float, noise: float, method: str) -> list[str]:
    """The refusals that do not judge the intervals: convergence, share explained, window length,
    bounds, frequency sign and amplitude over noise (in the order :func:`fit_weave` reports them)."""
    sigma, omega, _c1, c2, c3 = p
    reasons = []
    if not np.all(np.isfinite(p)):
        return ["the fit did not converge to finite values"]
    if r2 < MIN_R_SQUARED:
        reasons.append(f"the model explains only {100 * max(r2, 0):.0f} % of the signal's variance (need {100 * MIN_R_SQUARED:.0f} %)")
    if omega * duration < math.pi:
        reasons.append(f"the window ({duration:.2f} s) holds less than half a period at omega {omega:.2f} rad/s")
    if method == "default":
        if min(abs(sigma - SIGMA_BOUNDS[0]), abs(sigma - SIGMA_BOUNDS[1])) < 1e-3:
            reasons.append(f"sigma ran into its bound ({sigma:.2f} rad/s): no decaying or growing oscillation")
        if min(abs(omega - OMEGA_BOUNDS[0]), abs(omega - OMEGA_BOUNDS[1])) < 1e-3:
            reasons.append(f"omega ran into its bound ({omega:.2f} rad/s): no oscillation in range")
    if not (omega > 0):
        reasons.append(f"omega {omega:.3g} rad/s is not a positive frequency")
    amplitude = math.hypot(c2, c3)
    if noise > 0 and amplitude < 3 * noise:
        reasons.append(f"oscillation amplitude {amplitude:.3g} is below 3x the residual noise {noise:.3g}")
    return reasons


def _checked_samples(t: ArrayLike, q: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``t`` (s) and ``q`` as flat float arrays, or ValueError naming what is wrong with them."""
    t = np.asarray(t, dtype=float).ravel()
    q = np.asarray(q, dtype=float).ravel()
    if t.shape != q.shape:
        raise ValueError(f"t and q differ in length ({t.size} vs {q.size})")
    if t.size < 10:
        raise ValueError(f"need at least 10 samples for a weave fit, got {t.size}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        raise ValueError("t and q must be finite")
    return t, q


def fit_weave(t: ArrayLike, q: ArrayLike, *, method: str = "default",
              p0: Sequence[float] | None = None) -> WeaveFit:
    """Identify the weave eigenvalue from a lean-rate impulse response.

    Parameters
    ----------
    t : array_like
        Sample times, s (uniform; shifted so the window starts at t = 0).
    q : array_like
        Lean rate, rad/s (any signal dominated by the weave mode works).
    method : {"default", "thesis"}
        See the module docstring.
    p0 : sequence of 5 floats, optional
        Start (sigma, omega, c1, c2, c3); default from the data (``default``) or
        :data:`THESIS_P0` (``thesis``).

    Returns
    -------
    WeaveFit
        Always returned; check ``accepted`` (or call :meth:`WeaveFit.require_accepted`).

    Raises
    ------
    ValueError
        On malformed input (lengths, fewer than 10 samples, non-finite values, unknown method).
    """
    if method not in METHODS:
        raise ValueError(f"method: must be one of {METHODS}, got {method!r}")
    t, q = _checked_samples(t, q)
    t = t - t[0]
    n = t.size
    start = np.asarray(p0 if p0 is not None else (THESIS_P0 if method == "thesis" else _initial_guess(t, q)), dtype=float)
    if start.shape != (5,):
        raise ValueError("p0 must hold 5 values (sigma, omega, c1, c2, c3)")
    inflation = 1.0
    try:
        if method == "thesis":
            # the thesis's function orders the weights (cos, sin); the fit is the same
            def f(tt: NDArray[np.float64], sigma: float, omega: float, c1: float, c2: float, c3: float) -> NDArray[np.float64]:
                return weave_model(tt, sigma, omega, c1, c2, c3)
            p, cov = optimize.curve_fit(f, t, q, p0=start, maxfev=50000)
            dof = n - 5
        else:
            lo = [SIGMA_BOUNDS[0], OMEGA_BOUNDS[0], -np.inf, -np.inf, -np.inf]
            hi = [SIGMA_BOUNDS[1], OMEGA_BOUNDS[1], np.inf, np.inf, np.inf]
            start[:2] = np.clip(start[:2], np.add(lo[:2], 1e-6), np.subtract(hi[:2], 1e-6))
            res = optimize.least_squares(lambda p: weave_model(t, *p) - q, start, jac=lambda p: _jacobian(t, p),
                                         bounds=(lo, hi), method="trf", x_scale="jac", max_nfev=2000)
            p = res.x
            resid = res.fun
            jac = _jacobian(t, p)
            rho = max(_lag1_autocorrelation(resid), 0.0)
            inflation = math.sqrt((1 + rho) / (1 - rho)) if rho < 0.99 else 10.0
            dof = max(n * (1 - rho) / (1 + rho) - 5, 1.0)
            s2 = float(resid @ resid) / max(n - 5, 1)
            cov = np.linalg.pinv(jac.T @ jac) * s2 * inflation ** 2
    except (RuntimeError, np.linalg.LinAlgError, ValueError) as exc:
        nan = (math.nan, math.nan)
        return WeaveFit(math.nan, math.nan, math.nan, math.nan, math.nan, nan, nan, math.nan, math.nan, False,
                        (f"the fit failed: {exc}",), method, n)
    resid = weave_model(t, *p) - q
    ssr = float(resid @ resid)
    sst = float(((q - q.mean()) ** 2).sum())
    r2 = 1.0 - ssr / sst if sst > 0 else -math.inf
    nrmse = math.sqrt(ssr / sst) if sst > 0 else math.inf
    tq = float(stats.t.ppf(0.975, dof))
    with np.errstate(invalid="ignore"):
        std = np.sqrt(np.diag(cov)) if cov is not None and np.all(np.isfinite(cov)) else np.full(5, math.inf)
    ci_sigma = (float(p[0] - tq * std[0]), float(p[0] + tq * std[0]))
    ci_omega = (float(p[1] - tq * std[1]), float(p[1] + tq * std[1]))
    noise = math.sqrt(ssr / max(n - 5, 1))
    reasons = _check(p, ci_sigma, ci_omega, r2, float(t[-1] - t[0]), noise, method)
    return WeaveFit(sigma=float(p[0]), omega=float(p[1]), c1=float(p[2]), c2=float(p[3]), c3=float(p[4]),
                    ci95_sigma=ci_sigma, ci95_omega=ci_omega, r_squared=float(r2), nrmse=float(nrmse),
                    accepted=not reasons, reasons=tuple(reasons), method=method, n_samples=n,
                    extra={"start": start.tolist(), "ci_inflation": inflation})


@dataclass(frozen=True)
class ModelWeaveFit:
    """The default estimator's fit of a noise-free model response (:func:`fit_model_weave`).

    Attributes
    ----------
    sigma, omega : float
        Real and imaginary part of the fitted eigenvalue, rad/s.
    c1, c2, c3 : float
        Offset and sine/cosine weights, in the unit of the fitted signal.
    r_squared : float
        Share of the window's variance the model explains.
    reasons : tuple of str
        Why :func:`fit_weave` would refuse this fit for another reason than a wide interval
        (empty: it would accept it, or refuse it only as too uncertain).
    """

    sigma: float
    omega: float
    c1: float
    c2: float
    c3: float
    r_squared: float
    reasons: tuple[str, ...] = ()

    @property
    def usable(self) -> bool:
        """Whether the fit stands for what a recording's estimator reports (no refusal but the intervals')."""
        return not self.reasons


def _projection(t: NDArray[np.float64], q: NDArray[np.float64], sigma: float, omega: float) -> tuple[
        NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """At (sigma, omega): the best weights (c1, c2, c3), the residual (model - q) and the
    variable-projection Jacobian of that residual in (sigma, omega) (Kaufman's), shape (n, 2)."""
    e = np.exp(sigma * t)
    wt = omega * t
    basis = np.empty((t.size, 3))
    basis[:, 0] = 1.0
    es = np.multiply(e, np.sin(wt), out=basis[:, 1])
    ec = np.multiply(e, np.cos(wt), out=basis[:, 2])
    inverse = np.linalg.inv(basis.T @ basis)  # 3 x 3: one inverse is cheaper than two solves
    c = inverse @ (basis.T @ q)
    resid = basis @ c - q
    d = np.empty((t.size, 2))
    d[:, 0] = t * (c[1] * es + c[2] * ec)
    d[:, 1] = t * (c[1] * ec - c[2] * es)
    return c, resid, d - basis @ (inverse @ (basis.T @ d))


def fit_model_weave(t: ArrayLike, q: ArrayLike, p0: Sequence[float]) -> ModelWeaveFit:
    """The default estimator's fit of a noise-free model response, without its statistics.

    A prediction passes the model's own response through the recordings' estimator
    (:func:`fit_weave`, ``method="default"``) and keeps the fit unless a refusal other than a
    wide interval applies (on a noise-free response the interval only measures the other modes
    in the window). This gives that fit and those refusals at a fraction of the cost: the three
    linear weights are solved exactly for each (sigma, omega) (variable projection), so
    Levenberg-Marquardt steps run on two parameters within the same bounds, to convergence
    (a step below 1e-8 of the parameters, the trust-region fit's own tolerance); the least-squares minimum it lands in from ``p0`` is
    the one the five-parameter trust-region fit lands in, to that fit's tolerance (1e-8). The
    intervals, their Student factor and the residuals' autocorrelation are not computed; only
    their finiteness (the identifiability refusal) is checked, which holds when the Jacobian at
    the fit is finite. Recordings must keep going through :func:`fit_weave`.

    Parameters
    ----------
    t : array_like
        Sample times, s (uniform; shifted so the window starts at t = 0).
    q : array_like
        Model lean rate, rad/s.
    p0 : sequence of 5 floats
        Start (sigma, omega, c1, c2, c3); only sigma and omega are used (the weights follow).

    Returns
    -------
    ModelWeaveFit

    Raises
    ------
    ValueError
        On malformed input, as :func:`fit_weave`.
    """
    t, q = _checked_samples(t, q)
    start = np.asarray(p0, dtype=float)
    if start.shape != (5,):
        raise ValueError("p0 must hold 5 values (sigma, omega, c1, c2, c3)")
    t = t - t[0]
    n = t.size
    lo = np.array([SIGMA_BOUNDS[0], OMEGA_BOUNDS[0]])
    hi = np.array([SIGMA_BOUNDS[1], OMEGA_BOUNDS[1]])
    theta = np.clip(start[:2], lo + 1e-6, hi - 1e-6)
    failed = ModelWeaveFit(math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, ("the fit failed",))
    with np.errstate(all="ignore"):
        try:
            sigma, omega = float(theta[0]), float(theta[1])
            c, resid, jac = _projection(t, q, sigma, omega)
            cost = float(resid @ resid)
            damping = 0.0  # Gauss-Newton while it lowers the cost, Levenberg-Marquardt when not
            for _ in range(MAX_MODEL_STEPS):  # on plain floats: two parameters, the loop's overhead counts
                if not math.isfinite(cost):
                    return failed
                (a, b), (_, d) = (jac.T @ jac).tolist()
                g0, g1 = (jac.T @ resid).tolist()
                a, d = a * (1 + damping), d * (1 + damping)
                det = a * d - b * b
                if not det > 0:
                    damping = max(10 * damping, 1e-3)
                    if damping > 1e12:
                        break
                    continue
                sigma_t = min(max(sigma - (d * g0 - b * g1) / det, SIGMA_BOUNDS[0]), SIGMA_BOUNDS[1])
                omega_t = min(max(omega - (a * g1 - b * g0) / det, OMEGA_BOUNDS[0]), OMEGA_BOUNDS[1])
                c_t, resid_t, jac_t = _projection(t, q, sigma_t, omega_t)
                cost_t = float(resid_t @ resid_t)
                if cost_t <= cost:
                    small = (abs(sigma_t - sigma) <= MODEL_XTOL * (abs(sigma_t) + MODEL_XTOL)
                             and abs(omega_t - omega) <= MODEL_XTOL * (abs(omega_t) + MODEL_XTOL))
                    sigma, omega, c, resid, jac, cost = sigma_t, omega_t, c_t, resid_t, jac_t, cost_t
                    damping /= 10
                    if small:
                        break
                else:
                    damping = max(10 * damping, 1e-3)
                    if damping > 1e12:  # no step lowers the cost: a minimum to rounding
                        break
        except np.linalg.LinAlgError:
            return failed
        p = np.array([sigma, omega, *c])
        ssr = float(resid @ resid)
        sst = float(((q - q.mean()) ** 2).sum())
        r2 = 1.0 - ssr / sst if sst > 0 else -math.inf
        reasons = _shape_reasons(p, r2, float(t[-1] - t[0]), math.sqrt(ssr / max(n - 5, 1)), "default")
        if np.all(np.isfinite(p)) and not np.all(np.isfinite(_jacobian(t, p))):
            reasons.append("the parameters are not identifiable from this window (singular covariance)")
    return ModelWeaveFit(float(p[0]), float(p[1]), float(p[2]), float(p[3]), float(p[4]), float(r2), tuple(reasons))
