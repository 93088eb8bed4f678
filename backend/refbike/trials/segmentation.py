"""Automatic segmentation of recordings into analysis windows.

- Impulse trials: a lateral push shows as a burst of ``y_acceleration`` followed by a lean-rate
  swing in the same direction; the window starts at the first lean-rate peak after the push (where
  the push has ended and the free response begins, as in the thesis) and lasts one second.
- Sine trials: complex demodulation of the steer torque at the trial frequency gives a local
  amplitude and phase; steady stretches (amplitude within a band, phase not drifting) are cut to
  whole periods and scored at the frequency the hand actually gave there (the FFT peak refined by
  a sine fit, as the thesis takes the input frequency), not at the nominal one.

Every window carries a quality score in [0, 1]; a person can replace any window with
:func:`~refbike.trials.windows.override_window`, which keeps the detected one as ``original``.
Inputs are plain arrays, so simulated responses segment the same way.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .frequency_response import identify_frequency, sine_amplitude
from .weave_fit import fit_weave
from .windows import Window

__all__ = ["detect_impulses", "detect_sine_segments", "segment_recording", "IMPULSE_WINDOW_S"]

IMPULSE_WINDOW_S = 1.0
_PUSH_ACCEL = 1.5          # m/s^2, smoothed lateral acceleration that counts as a push
_MIN_PEAK_RATE = 0.12      # rad/s, smallest lean-rate swing treated as a response
_REFRACTORY_S = 4.0        # s: the free response rings for seconds; pushes come 8-10 s apart
_MIN_RELATIVE_PEAK = 0.55  # response peak / the recording's strong pushes (75th percentile)
_MAX_PRE_ACTIVITY = 0.25   # lean-rate RMS before the push / response peak
_PRE_PUSH_S = (3.3, 1.3)   # s before the window start: the 2 s before the push (push itself excluded)
_MAX_AFTER_GROWTH = 2.0    # largest lean rate in the second after the window / response peak
_MARKER_ACCEL = 0.8        # m/s^2, smoothed fore-aft acceleration of the pre-push movement (thesis 3-3)
_MARKER_LOOKBACK_S = 4.0   # s before the window in which the marker must lie


def _smooth(x: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    if n <= 1:
        return x
    return np.convolve(x, np.ones(n) / n, mode="same")


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(start, stop) of the True runs of ``mask``."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def _ramp(x: float, zero: float, one: float) -> float:
    """0 at ``zero``, 1 at ``one`` (either order), linear between, clipped."""
    if not math.isfinite(x):
        return 0.0
    return float(np.clip((x - zero) / (one - zero), 0.0, 1.0))


def detect_impulses(lean_rate: ArrayLike, y_acceleration: ArrayLike, sample_rate_hz: float = 100.0, *,
                    window_s: float = IMPULSE_WINDOW_S, min_quality: float = 0.5,
                    x_acceleration: ArrayLike | None = None) -> list[Window]:
    """Find the impulse responses a careful analyst would keep.

    Every lateral push with a lean-rate response is a candidate; its window starts at the first
    lean-rate peak after the push and lasts ``window_s``. The window's quality is the *weakest* of
    these scores (each 0..1, 0.5 at the acceptance limit):

    - ``fit``: R^2 of a weave fit (0 when the fit is refused);
    - ``strength``: response peak over the recording's strong pushes (75th percentile of the
      candidates); 0.5 at 55 %: a weak push barely lifts the weave above the treadmill wobble
      and the steer friction;
    - ``settled``: the bicycle was at rest before the push: lean-rate RMS over the 2 s before
      the push against the response peak, 0.5 at 25 % (a push into a still-ringing response is
      not an impulse response from rest);
    - ``undisturbed``: the second after the window stays free: its largest lean rate against
      the response peak, 0.5 at 2x (a catch or a new push, not a decaying free response);
    - ``marker`` (only when ``x_acceleration`` is given and the recording follows the thesis
      protocol, i.e. most pushes carry it): the fore-aft movement the experimenter made before
      each deliberate push (thesis section 3-3), peak |x acceleration| over the 4 s before the
      window, 0.5 at 0.8 m/s^2. Pushes without it are corrections, not trials.

    Parameters
    ----------
    lean_rate : array_like
        rad/s.
    y_acceleration : array_like
        Lateral acceleration, m/s^2 (marks the pushes).
    sample_rate_hz : float
    window_s : float
        Window length, s (the thesis used 1 s).
    min_quality : float
        Windows scoring below are dropped (``min_quality=0`` returns every candidate, scored).
    x_acceleration : array_like, optional
        Longitudinal acceleration, m/s^2 (the protocol's push marker).

    Returns
    -------
    list of Window
        ``kind="impulse"``, ``source="auto"``, in time order; ``note`` gives the scores.
    """
    q = np.asarray(lean_rate, dtype=float)
    acc = np.asarray(y_acceleration, dtype=float)
    fs = float(sample_rate_hz)
    n_win = int(round(window_s * fs))
    smooth_n = max(int(0.05 * fs), 1)
    acc_s = _smooth(acc - np.median(acc), smooth_n)
    q_s = _smooth(q, 3)
    noise = 1.4826 * float(np.median(np.abs(np.diff(q)))) / math.sqrt(2)
    peak_min = max(_MIN_PEAK_RATE, 8 * noise)
    ax_s = None
    if x_acceleration is not None:
        ax = np.asarray(x_acceleration, dtype=float)
        if ax.shape != q.shape:
            raise ValueError(f"x_acceleration: length {ax.size} differs from lean_rate ({q.size})")
        ax_s = _smooth(ax - np.median(ax), max(int(0.5 * fs), 1))
    cands: list[dict] = []
    next_allowed = 0
    for start, stop in _runs(np.abs(acc_s) > _PUSH_ACCEL):
        if start < next_allowed or stop - start < max(int(0.03 * fs), 2):
            continue
        sign = 1.0 if acc_s[start:stop].mean() > 0 else -1.0
        search_end = min(stop + int(0.4 * fs), q.size - n_win)
        if search_end <= start:
            continue
        seg = sign * q_s[start:search_end]
        # first local maximum of the response in the push direction, above the noise
        k = int(np.argmax(seg))
        above = np.flatnonzero(seg > peak_min)
        if not above.size or seg[k] < peak_min:
            continue
        # walk from the first crossing to the first peak (not the global one if it rings later)
        i = int(above[0])
        while i + 1 < seg.size and seg[i + 1] >= seg[i]:
            i += 1
        # a fast mode (tyre, steer) can ring while the push still acts: a free response starts
        # only once the push is over, so pass peaks that come before its end. A push well above
        # the threshold ends where its threshold run does, less the smoothing's reach; a push
        # barely above it has a run shorter than itself, and ends where the smoothed push falls
        # through half its height (for a box smoothing, the push's last sample)
        reach = sign * acc_s[start:min(stop + smooth_n, q.size)]
        push_end = stop - smooth_n // 2
        if reach.max() < 2 * _PUSH_ACCEL:
            push_end = max(push_end, start + int(np.flatnonzero(reach >= 0.5 * reach.max())[-1]) + 1)
        while start + i < push_end and i + 1 < seg.size:
            while i + 1 < seg.size and seg[i + 1] < seg[i]:
                i += 1
            while i + 1 < seg.size and seg[i + 1] >= seg[i]:
                i += 1
        # the peak of the raw signal next to the smoothed one (smoothing shifts a skewed peak)
        w0 = start + i
        if 0 < w0 < q.size - 1:
            w0 += int(np.argmax(sign * q[w0 - 1:w0 + 2])) - 1
        w1 = w0 + n_win
        if w1 > q.size:
            continue
        next_allowed = w0 + int(_REFRACTORY_S * fs)
        fit = fit_weave(np.arange(n_win) / fs, q[w0:w1])
        peak = abs(float(q[w0]))
        p0, p1 = w0 - int(_PRE_PUSH_S[0] * fs), w0 - int(_PRE_PUSH_S[1] * fs)
        pre = float(np.std(q[max(p0, 0):p1])) if p1 - max(p0, 0) >= 10 else 0.0
        after = q[w1:min(w1 + int(1.0 * fs), q.size)]
        marker = float(np.max(np.abs(ax_s[max(w0 - int(_MARKER_LOOKBACK_S * fs), 0):w0]))) if ax_s is not None else math.nan
        cands.append({"w0": w0, "w1": w1, "sign": sign, "push": float(sign * acc_s[start:stop].max() if sign > 0 else acc_s[start:stop].min()),
                      "peak": peak, "fit": max(fit.r_squared, 0.0) if fit.accepted else 0.0, "r2": fit.r_squared,
                      "settled": _ramp(pre / peak, _MAX_PRE_ACTIVITY + 0.15, _MAX_PRE_ACTIVITY - 0.15),
                      "undisturbed": _ramp(float(np.max(np.abs(after))) / peak if after.size else 0.0,
                                           _MAX_AFTER_GROWTH + 1.0, _MAX_AFTER_GROWTH - 1.0),
                      "marker_ms2": marker})
    if not cands:
        return []
    # the protocol marker counts only where the recording uses it (most pushes carry one)
    use_marker = ax_s is not None and np.mean([c["marker_ms2"] >= _MARKER_ACCEL for c in cands]) >= 0.5
    for c in cands:
        c["marker"] = _ramp(c["marker_ms2"], _MARKER_ACCEL - 0.5, _MARKER_ACCEL + 0.5) if use_marker else 1.0
    strong = [c["peak"] for c in cands if c["fit"] > 0 and c["marker"] >= 0.5] or [c["peak"] for c in cands]
    reference = float(np.quantile(strong, 0.75))
    windows: list[Window] = []
    for c in cands:
        rel = c["peak"] / reference
        c["strength"] = _ramp(rel, _MIN_RELATIVE_PEAK - 0.25, _MIN_RELATIVE_PEAK + 0.25)
        scores = {name: c[name] for name in ("fit", "strength", "settled", "undisturbed", "marker")}
        quality = min(scores.values())
        if quality < min_quality:
            continue
        weakest = min(scores, key=scores.get)
        note = (f"push {c['push']:+.1f} m/s^2, peak {c['sign'] * c['peak']:+.2f} rad/s ({100 * rel:.0f} % of the "
                f"strong pushes), fit R^2 {c['r2']:.2f}; scores " + ", ".join(f"{k} {v:.2f}" for k, v in scores.items())
                + f"; limited by {weakest}")
        windows.append(Window(start=c["w0"], stop=c["w1"], kind="impulse", quality=round(quality, 4), source="auto", note=note))
    return windows


def detect_sine_segments(torque: ArrayLike, frequency_hz: float, sample_rate_hz: float = 100.0, *,
                         min_periods: float = 2.0, amplitude_band: float = 0.3,
                         min_quality: float = 0.5) -> list[Window]:
    """Find steady sinusoidal stretches of the steer torque.

    Parameters
    ----------
    torque : array_like
        Input steer torque, N m.
    frequency_hz : float
        Nominal input frequency, Hz.
    sample_rate_hz : float
    min_periods : float
        Shortest segment, in periods.
    amplitude_band : float
        Allowed relative deviation of the local amplitude from the segment's median.
    min_quality : float
        Segments scoring below are dropped (score: R^2 of a sine fit at the segment's identified
        frequency, times amplitude steadiness).

    Returns
    -------
    list of Window
        ``kind="sine"``, cut to whole periods, in time order.
    """
    u = np.asarray(torque, dtype=float)
    fs = float(sample_rate_hz)
    f = float(frequency_hz)
    period = fs / f
    p = max(int(round(period)), 2)
    t = np.arange(u.size) / fs
    centred = u - _smooth(u, p)
    z = _smooth(centred * np.exp(-2j * math.pi * f * t), p)
    amp = 2 * np.abs(z)
    phase = np.unwrap(np.angle(z))
    f_local = f - np.gradient(_smooth(phase, p)) * fs / (2 * math.pi)
    floor = 4 * 1.4826 * float(np.median(np.abs(np.diff(u)))) + 1e-9
    level = max(0.3 * float(np.quantile(amp, 0.99)), floor)
    windows: list[Window] = []
    for start, stop in _runs((amp > level) & (np.abs(f_local - f) < 0.15 * f)):
        med = float(np.median(amp[start:stop]))
        steady = np.abs(amp[start:stop] / med - 1) < amplitude_band
        for s0, s1 in _runs(steady):
            s0, s1 = start + s0, start + s1
            n_periods = math.floor((s1 - s0) / period)
            if n_periods < min_periods:
                continue
            length = int(round(n_periods * period))
            w0 = s0 + (s1 - s0 - length) // 2
            w1 = w0 + length
            # A hand-made sine drifts a few per cent off the nominal frequency; over 8-10 periods
            # that phase drift alone would pull a nominal-frequency R^2 below 0.5 (it dropped 5 of
            # the 46 hand-picked windows), so the fit is scored at the locally identified frequency.
            f_seg = identify_frequency(t[w0:w1], u[w0:w1], f)
            _, _, r2 = sine_amplitude(t[w0:w1], u[w0:w1], f_seg)
            seg_amp = amp[w0:w1]
            steadiness = 1 - min(float(np.std(seg_amp) / np.mean(seg_amp)), 1.0)
            quality = max(r2, 0.0) * steadiness
            if quality < min_quality:
                continue
            windows.append(Window(start=int(w0), stop=int(w1), kind="sine", quality=round(quality, 4), source="auto",
                                  note=f"{n_periods} periods at {f_seg:.3f} Hz (nominal {f:g}), amplitude "
                                       f"{np.mean(seg_amp):.2f} N m, R^2 {r2:.2f}"))
    return windows


def segment_recording(recording, *, frequency_hz: float | None = None) -> list[Window]:
    """Segment a :class:`~refbike.trials.recording.Recording` by its metadata's kind."""
    md = recording.metadata
    if md.kind == "impulse":
        ax = recording["x_acceleration"] if "x_acceleration" in recording else None
        return detect_impulses(recording["lean_rate"], recording["y_acceleration"], recording.sample_rate_hz,
                               x_acceleration=ax)
    if md.kind == "sine":
        f = frequency_hz or md.frequency_hz
        if f is None:
            raise ValueError(f"{recording.name}: a sine trial needs frequency_hz to be segmented")
        return detect_sine_segments(recording["hand_torque"], f, recording.sample_rate_hz)
    raise ValueError(f"{recording.name}: unknown trial kind {md.kind!r}; set it in the manifest or the upload form")
