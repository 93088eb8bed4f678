"""Frequency response at the input frequency: gain and phase from steer torque to an output.

Both estimators take plain arrays (recorded or simulated):

- :func:`sine_fit_response` (default): least-squares fit of offset + linear drift + cos + sin at
  the identified frequency to input and output; gain, phase and their standard errors from the
  fits' covariances (first-order propagation).
- :func:`fft_response` (the thesis's method): ratio of FFT magnitudes at the input's spectral peak
  (DC ignored) over a window of whole periods.

:func:`identify_frequency` refines the input frequency from a nominal value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize

__all__ = ["ResponsePoint", "identify_frequency", "sine_fit_response", "fft_response", "sine_amplitude", "sine_design", "gain_phase"]


@dataclass(frozen=True)
class ResponsePoint:
    """Output/input at one frequency.

    Attributes
    ----------
    frequency_hz : float
    gain : float
        |Y/U| in output unit per N m.
    gain_db : float
        20 log10(gain).
    gain_db_std : float
        Standard error of ``gain_db`` (NaN for the FFT method).
    phase_deg : float
        arg(Y/U), degrees in (-180, 180].
    phase_deg_std : float
    coherence : float
        Share of the output's variance explained by the sinusoid at this frequency (0..1).
    method : str
    """

    frequency_hz: float
    gain: float
    gain_db: float
    gain_db_std: float
    phase_deg: float
    phase_deg_std: float
    coherence: float
    method: str

    def as_dict(self) -> dict[str, Any]:
        """JSON-able dict."""
        return dict(self.__dict__)


def sine_design(t: NDArray[np.float64], f: float) -> NDArray[np.float64]:
    """Design matrix of the sine fit (:func:`sine_amplitude`): columns 1, t - mean(t), cos(w t), sin(w t).

    Parameters
    ----------
    t : ndarray
        Sample times, s.
    f : float
        Frequency, Hz.
    """
    w = 2 * math.pi * f
    tc = t - t.mean()
    return np.column_stack([np.ones_like(t), tc, np.cos(w * t), np.sin(w * t)])


def gain_phase(h: complex) -> tuple[float, float]:
    """Gain (dB; -inf for 0) and phase (deg, in (-180, 180]) of a complex frequency response ``h``."""
    gain = abs(h)
    return (20 * math.log10(gain) if gain > 0 else -math.inf), math.degrees(math.atan2(h.imag, h.real))


def sine_amplitude(t: ArrayLike, y: ArrayLike, frequency_hz: float) -> tuple[complex, NDArray[np.float64], float]:
    """Fit y = a + b t + Re(Y exp(-i w t)) ... returning the phasor ``Y = A_cos - i A_sin``.

    Returns
    -------
    phasor : complex
        Amplitude and phase of the component at ``frequency_hz`` (y ~ Re(phasor e^{i w t})).
    cov : ndarray, shape (2, 2)
        Covariance of (Re, Im) of the phasor.
    r2 : float
        Variance share explained by the sinusoid (after offset and drift).
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    X = sine_design(t, frequency_hz)
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    resid = y - X @ coef
    dof = max(t.size - 4, 1)
    s2 = float(resid @ resid) / dof
    cov_all = np.linalg.pinv(X.T @ X) * s2
    # y = A cos + B sin = Re((A - iB) e^{iwt})
    phasor = complex(coef[2], -coef[3])
    cov = cov_all[2:, 2:] * np.array([[1, -1], [-1, 1]])
    detrended = y - X[:, :2] @ coef[:2]
    sst = float(((detrended - detrended.mean()) ** 2).sum())
    r2 = 1 - float(resid @ resid) / sst if sst > 0 else 0.0
    return phasor, cov, r2


def identify_frequency(t: ArrayLike, u: ArrayLike, nominal_hz: float | None = None) -> float:
    """Frequency of the dominant sinusoid in ``u``, Hz: FFT peak (near ``nominal_hz`` if given),
    refined by a nonlinear least-squares sine fit."""
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    dt = float(np.median(np.diff(t)))
    n = t.size
    spec = np.abs(np.fft.rfft(u - u.mean(), n=8 * n))
    freqs = np.fft.rfftfreq(8 * n, dt)
    mask = freqs > 0.2
    if nominal_hz is not None:
        mask &= np.abs(freqs - nominal_hz) < 0.25 * nominal_hz
    f0 = float(freqs[mask][int(np.argmax(spec[mask]))])

    def cost(f: NDArray[np.float64]) -> NDArray[np.float64]:
        X = sine_design(t, float(f[0]))
        coef, *_ = np.linalg.lstsq(X, u, rcond=None)
        return u - X @ coef

    res = optimize.least_squares(cost, [f0], bounds=([f0 * 0.9], [f0 * 1.1]), x_scale=[f0 * 0.01])
    return float(res.x[0])


def sine_fit_response(t: ArrayLike, u: ArrayLike, y: ArrayLike, frequency_hz: float) -> ResponsePoint:
    """Gain and phase of ``y`` over ``u`` at ``frequency_hz`` by least-squares sine fits.

    Parameters
    ----------
    t : array_like
        Times, s.
    u : array_like
        Input (steer torque, N m).
    y : array_like
        Output (lean rate rad/s, fork angle rad, ...).
    frequency_hz : float
        Input frequency (see :func:`identify_frequency`).
    """
    pu, cu, _ = sine_amplitude(t, u, frequency_hz)
    py, cy, r2 = sine_amplitude(t, y, frequency_hz)
    h = py / pu
    gain = abs(h)
    # d log|H| and d arg H from the (independent) phasor errors: var ~ var(Re,Im)/|p|^2 each
    rel_u = math.sqrt(max(np.trace(cu), 0) / 2) / abs(pu)
    rel_y = math.sqrt(max(np.trace(cy), 0) / 2) / abs(py) if abs(py) > 0 else math.inf
    rel = math.hypot(rel_u, rel_y)
    gain_db, phase_deg = gain_phase(h)
    return ResponsePoint(frequency_hz=float(frequency_hz), gain=gain, gain_db=gain_db,
                         gain_db_std=20 / math.log(10) * rel, phase_deg=phase_deg,
                         phase_deg_std=math.degrees(rel), coherence=float(r2), method="sine_fit")


def fft_response(u: ArrayLike, y: ArrayLike, sample_rate_hz: float) -> ResponsePoint:
    """The thesis's estimate: |FFT(y)| / |FFT(u)| at the input's largest non-DC bin.

    The window should hold whole periods (as the hand-picked ones do); the output's peak is taken
    at its own largest non-DC bin, as in the thesis's script.
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    U = np.fft.rfft(u)
    Y = np.fft.rfft(y)
    freqs = np.fft.rfftfreq(u.size, 1.0 / sample_rate_hz)
    ku = 1 + int(np.argmax(np.abs(U[1:])))
    ky = 1 + int(np.argmax(np.abs(Y[1:])))
    gain = float(np.abs(Y[ky]) / np.abs(U[ku]))
    h = Y[ku] / U[ku]
    power = np.abs(Y[1:]) ** 2
    return ResponsePoint(frequency_hz=float(freqs[ku]), gain=gain, gain_db=20 * math.log10(gain),
                         gain_db_std=math.nan, phase_deg=math.degrees(float(np.angle(h))), phase_deg_std=math.nan,
                         coherence=float(power[ky - 1] / power.sum()) if power.sum() > 0 else 0.0, method="fft")
