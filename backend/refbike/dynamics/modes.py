"""Eigenvalues over speed: continuous mode tracking, labels, critical speeds, uncertainty bands.

A *system* here is any callable that maps an array of speeds (m/s, shape (n,)) to state matrices
of shape (n, 4, 4): the open-loop plant (:func:`plant_system`) or one of the closed loops of
:mod:`refbike.dynamics.closed_loop`. Everything is vectorised over speed; the only Python loop is
the cheap integer composition of the per-step eigenvalue assignments.

Labels follow Meijaard et al. (2007): *weave* is the oscillatory pair, *capsize* the slow real
mode and *castor* the fast real mode. Labels are decided where they are unambiguous (one complex
pair and two real eigenvalues) and carried along the continuous tracks elsewhere, so the
closed-loop weave at low speed (where a second complex pair exists) is the one connected to the
weave at higher speeds.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq, linear_sum_assignment

from refbike.dynamics.parameters import ParameterSet
from refbike.dynamics.roots import eigvals
from refbike.dynamics.whipple import BenchmarkMatrices, state_space

__all__ = [
    "System",
    "MODE_NAMES",
    "EigenSweep",
    "plant_system",
    "track_eigenvalues",
    "eigen_sweep",
    "eigen_bands",
]

System = Callable[[NDArray[np.float64]], NDArray[np.float64]]
MODE_NAMES: tuple[str, ...] = ("weave", "capsize", "castor")

_PERMUTATIONS = np.array(list(itertools.permutations(range(4))), dtype=np.intp)  # (24, 4)
_PERM_INDEX = {tuple(p): k for k, p in enumerate(_PERMUTATIONS.tolist())}
_IDENTITY = _PERM_INDEX[(0, 1, 2, 3)]
#: _COMPOSE[p][o]: track order o (track k at raw index o[k]) followed by step p (raw j -> p[j])
_COMPOSE = [[_PERM_INDEX[tuple(int(p[o_k]) for o_k in o)] for o in _PERMUTATIONS] for p in _PERMUTATIONS]
_COMPLEX_TOL = 1e-9  # |imag| (rad/s) above which an eigenvalue counts as oscillatory


def plant_system(params: ParameterSet | Mapping[str, Any] | BenchmarkMatrices) -> System:
    """The open-loop bicycle as a :data:`System` (state matrix as a function of speed)."""

    def system(speeds: NDArray[np.float64]) -> NDArray[np.float64]:
        return state_space(params, speeds)[0]

    return system


def track_eigenvalues(eigs: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """Reorder eigenvalues so that each column is a continuous track over the speed grid.

    Between neighbouring speeds the assignment that minimises the summed squared distance is
    chosen among all 24 permutations; the assignments are then composed along the grid.

    Parameters
    ----------
    eigs : ndarray, shape (..., n, 4)
        Eigenvalues per speed, in any order.

    Returns
    -------
    ndarray, shape (..., n, 4)
        The same eigenvalues, columns continuous in speed.
    """
    eigs = np.asarray(eigs)
    n = eigs.shape[-2]
    if n < 2:
        return eigs.copy()
    prev, nxt = eigs[..., :-1, :], eigs[..., 1:, :]
    # sum_j |nxt[p(j)] - prev[j]|^2 = const - 2 sum_j Re(conj(prev[j]) nxt[p(j)]): maximise the
    # overlap of permutation p instead (real gathers only)
    overlap = (prev.real[..., :, None] * nxt.real[..., None, :] + prev.imag[..., :, None] * nxt.imag[..., None, :])
    score = overlap[..., np.arange(4), _PERMUTATIONS].sum(axis=-1)  # (..., n-1, 24)
    best = np.argmax(score, axis=-1)  # (..., n-1)
    # compose the assignments along the grid as permutation indices (a scan over small ints)
    flat_best = best.reshape(-1, n - 1)
    codes = np.empty(flat_best.shape[:1] + (n,), dtype=np.intp)
    codes[:, 0] = _IDENTITY
    for b in range(flat_best.shape[0]):
        codes[b, 1:] = list(itertools.accumulate(flat_best[b].tolist(), lambda o, p: _COMPOSE[p][o], initial=_IDENTITY))[1:]
    order = _PERMUTATIONS[codes].reshape(eigs.shape)
    return np.take_along_axis(eigs, order, axis=-1)


def _label_tracks(tracks: NDArray[np.complex128]) -> tuple[str, ...]:
    """Label the four tracks weave/weave/capsize/castor by votes at unambiguous speeds."""
    is_complex = np.abs(tracks.imag) > _COMPLEX_TOL
    n_complex = is_complex.sum(axis=1)
    votes = np.zeros((4, 3))  # columns: weave, capsize, castor
    clear = n_complex == 2
    if clear.any():
        t = tracks[clear]
        c = is_complex[clear]
        votes[:, 0] += c.sum(axis=0)
        real_part = np.where(c, np.inf, t.real)
        castor = np.argmin(real_part, axis=1)
        real_part_cap = np.where(c, -np.inf, t.real)
        capsize = np.argmax(real_part_cap, axis=1)
        np.add.at(votes[:, 2], castor, 1)
        np.add.at(votes[:, 1], capsize, 1)
    if votes.sum() == 0:
        mean = tracks.mean(axis=0)
        if (n_complex == 0).all():
            # all real (the standing/very slow bicycle): the two largest form the weave pair
            order = np.argsort(mean.real)
            votes[order[0], 2] = votes[order[1], 1] = 1
            votes[order[2], 0] = votes[order[3], 0] = 1
        else:
            # two oscillatory pairs everywhere: the faster one is the weave
            votes[:, 0] = np.abs(mean.imag)
    # two weave slots, one capsize, one castor; maximise the votes
    slots = votes[:, [0, 0, 1, 2]]
    row, col = linear_sum_assignment(-slots)
    names = ["weave", "weave", "capsize", "castor"]
    labels = ["other"] * 4
    for r, cidx in zip(row, col):
        labels[r] = names[cidx] if slots[r, cidx] > 0 else "other"
    return tuple(labels)


@dataclass(frozen=True)
class EigenSweep:
    """Tracked, labelled eigenvalues of a system over a speed grid.

    Attributes
    ----------
    speeds : ndarray, shape (n,)
        Speeds, m/s.
    eigenvalues : ndarray, shape (n, 4), complex
        Eigenvalues, 1/s; column k is continuous track k.
    labels : tuple of str
        Label of each track: ``weave`` (twice), ``capsize``, ``castor`` or ``other``.
    modes : dict of str to ndarray, shape (n,), complex
        Per mode one eigenvalue per speed (the weave's with positive imaginary part), NaN where
        the mode is absent (e.g. the weave pair split into two real eigenvalues).
    weave_speed, capsize_speed : float or None
        Where the weave becomes stable and the capsize mode unstable (m/s), refined by root
        finding; None when the grid does not bracket it.
    crossings : list of dict
        Every zero crossing of a mode's real part: ``mode``, ``speed``, ``direction``
        (``"stabilising"`` or ``"destabilising"``).
    """

    speeds: NDArray[np.float64]
    eigenvalues: NDArray[np.complex128]
    labels: tuple[str, ...]
    modes: dict[str, NDArray[np.complex128]]
    weave_speed: float | None = None
    capsize_speed: float | None = None
    crossings: list[dict[str, Any]] = field(default_factory=list)

    def mode_pairs(self, name: str) -> list[list[float] | None]:
        """The contract's per-speed ``[re, im]`` (or None) list for one mode."""
        values = self.modes[name]
        return [None if np.isnan(z) else [float(z.real), float(z.imag)] for z in values]


def _mode_values(tracks: NDArray[np.complex128], labels: tuple[str, ...]) -> dict[str, NDArray[np.complex128]]:
    n = tracks.shape[0]
    modes: dict[str, NDArray[np.complex128]] = {}
    weave_cols = [k for k, lab in enumerate(labels) if lab == "weave"]
    weave = np.full(n, np.nan + 0j)
    if weave_cols:
        w = tracks[:, weave_cols]
        upper = np.argmax(w.imag, axis=1)
        cand = w[np.arange(n), upper]
        weave = np.where(np.abs(cand.imag) > _COMPLEX_TOL, cand, np.nan + 0j)
    modes["weave"] = weave
    for name in ("capsize", "castor"):
        cols = [k for k, lab in enumerate(labels) if lab == name]
        modes[name] = tracks[:, cols[0]].copy() if cols else np.full(n, np.nan + 0j)
    return modes


def _refine_crossing(system: System, v_lo: float, v_hi: float, z_lo: complex, z_hi: complex) -> float:
    """Speed where the real part of the eigenvalue followed from z_lo to z_hi is zero."""

    def real_part(v: float) -> float:
        eigs = np.linalg.eigvals(system(np.array([v]))[0])
        frac = (v - v_lo) / (v_hi - v_lo)
        guess = z_lo + frac * (z_hi - z_lo)
        return float(eigs[np.argmin(np.abs(eigs - guess))].real)

    return float(brentq(real_part, v_lo, v_hi, xtol=1e-14, rtol=4 * np.finfo(float).eps, maxiter=200))


def _find_crossings(system: System, speeds: NDArray[np.float64], modes: dict[str, NDArray[np.complex128]]) -> list[dict[str, Any]]:
    found = []
    for name in MODE_NAMES:
        re = modes[name].real
        ok = ~np.isnan(re)
        idx = np.nonzero(ok[:-1] & ok[1:] & (np.sign(re[:-1]) != np.sign(re[1:])) & (re[:-1] != 0))[0]
        for i in idx:
            speed = _refine_crossing(system, speeds[i], speeds[i + 1], modes[name][i], modes[name][i + 1])
            direction = "stabilising" if re[i] > 0 else "destabilising"
            found.append({"mode": name, "speed": speed, "direction": direction})
    return sorted(found, key=lambda c: c["speed"])


_MAX_TRACK_STEP = 0.05  # m/s


def _tracking_grid(speeds: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """A grid containing ``speeds`` with steps of at most _MAX_TRACK_STEP, and their indices."""
    if speeds.size < 2 or np.max(np.diff(speeds)) <= _MAX_TRACK_STEP:
        return speeds, np.arange(speeds.size)
    pieces = [speeds[:1]]
    for a, b in zip(speeds[:-1], speeds[1:]):
        k = int(np.ceil((b - a) / _MAX_TRACK_STEP))
        pieces.append(np.linspace(a, b, k + 1)[1:])
    dense = np.concatenate(pieces)
    return dense, np.searchsorted(dense, speeds)


def eigen_sweep(system: System | ParameterSet | BenchmarkMatrices, speeds: ArrayLike, critical_speeds: bool = True) -> EigenSweep:
    """Eigenvalues of a system over a speed grid, tracked and labelled.

    Parameters
    ----------
    system : System, ParameterSet or BenchmarkMatrices
        A callable speeds -> state matrices, or a bicycle (its open-loop plant).
    speeds : array_like, shape (n,)
        Increasing speeds, m/s.
    critical_speeds : bool
        Refine weave and capsize critical speeds by root finding (a few extra eigenvalue
        evaluations per crossing).

    Returns
    -------
    EigenSweep
    """
    if not callable(system):
        system = plant_system(system)
    speeds = np.asarray(speeds, dtype=float).reshape(-1)
    if speeds.size == 0:
        raise ValueError("speeds: at least one speed is needed")
    if speeds.size > 1 and np.any(np.diff(speeds) <= 0):
        raise ValueError("speeds: must be strictly increasing")
    # tracking needs small steps: track on a refined grid and report the requested speeds
    dense, keep = _tracking_grid(speeds)
    tracks = track_eigenvalues(eigvals(system(dense)))
    labels = _label_tracks(tracks)
    dense_modes = _mode_values(tracks, labels)
    crossings = _find_crossings(system, dense, dense_modes) if critical_speeds and speeds.size > 1 else []
    tracks = tracks[keep]
    modes = {name: values[keep] for name, values in dense_modes.items()}
    weave_speed = next((c["speed"] for c in crossings if c["mode"] == "weave" and c["direction"] == "stabilising"), None)
    capsize_speed = next((c["speed"] for c in crossings if c["mode"] == "capsize" and c["direction"] == "destabilising"), None)
    return EigenSweep(speeds, tracks, labels, modes, weave_speed, capsize_speed, crossings)


@dataclass(frozen=True)
class EigenBands:
    """Uncertainty bands of the labelled modes.

    Attributes
    ----------
    speeds : ndarray, shape (n,)
    nominal : dict of str to ndarray (n,), complex
    lower, upper : dict of str to ndarray (n,), complex
        Quantiles of the real and imaginary parts separately (``lower.real`` is the low quantile
        of the real part), 1/s.
    n_samples : int
    """

    speeds: NDArray[np.float64]
    nominal: dict[str, NDArray[np.complex128]]
    lower: dict[str, NDArray[np.complex128]]
    upper: dict[str, NDArray[np.complex128]]
    n_samples: int


def eigen_bands(
    params: ParameterSet,
    speeds: ArrayLike,
    n_samples: int = 400,
    quantiles: tuple[float, float] = (0.025, 0.975),
    seed: int = 0,
    system_factory: Callable[[Mapping[str, Any]], System] | None = None,
) -> EigenBands:
    """Monte Carlo bands of the mode eigenvalues from the parameter uncertainties.

    Each uncertain parameter is drawn uniformly within ``[value - minus, value + plus]`` (the
    uncertainties are maximum measurement errors). In each sample a mode is the eigenvalue nearest
    to the nominal mode at that speed, which is sound while the bands stay narrower than the gaps
    between modes.

    Parameters
    ----------
    params : ParameterSet
        Nominal bicycle with uncertainties.
    speeds : array_like, shape (n,)
        Speeds, m/s.
    n_samples : int
        Number of Monte Carlo samples.
    quantiles : (float, float)
        Lower and upper quantile of the band.
    seed : int
        Random seed (bands are reproducible).
    system_factory : callable, optional
        Maps a dict of (array) parameter values to a :data:`System`; defaults to the plant.
    """
    speeds = np.asarray(speeds, dtype=float).reshape(-1)
    factory = system_factory or plant_system
    nominal = eigen_sweep(factory(dict(params.values)), speeds, critical_speeds=False)
    rng = np.random.default_rng(seed)
    sample: dict[str, Any] = {}
    for name, value in params.values.items():
        minus, plus = params.uncertainty.get(name, (0.0, 0.0))
        sample[name] = rng.uniform(value - minus, value + plus, size=(n_samples, 1)) if minus or plus else value
    eigs = eigvals(factory(sample)(speeds))
    eigs = np.broadcast_to(eigs, (n_samples,) + eigs.shape[-2:])  # (S, n, 4) even with no uncertainty
    lower, upper = {}, {}
    for name, nom in nominal.modes.items():
        idx = np.argmin(np.abs(eigs - nom[None, :, None]), axis=-1)
        picked = np.take_along_axis(eigs, idx[..., None], axis=-1)[..., 0]
        picked = np.where(np.isnan(nom)[None, :], np.nan + 0j, picked)
        lo_re, hi_re = np.quantile(picked.real, quantiles, axis=0)
        lo_im, hi_im = np.quantile(np.abs(picked.imag), quantiles, axis=0)
        lower[name] = lo_re + 1j * lo_im
        upper[name] = hi_re + 1j * hi_im
    return EigenBands(speeds, nominal.modes, lower, upper, n_samples)
