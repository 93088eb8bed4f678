"""How well a model-matching design survives an error in the plant model, batched.

The thesis's measure (Chapter 4-1-1, Appendix B-1): the controller is designed from the *nominal*
(measured) plant and applied to a *true* plant whose parameters differ; the loop should behave as
reference + SIL. Two numbers say how far it is off:

- the eigenvalue error: for every speed and all four eigenvalues, ``|eig(reference + SIL) -
  eig(controlled true plant + SIL)|`` after pairing the eigenvalues (optimal assignment over the
  24 permutations), averaged over speeds and eigenvalues (1/s);
- the Bode error: ``|gain_ref - gain_true|`` in dB from hand torque to lean rate and to fork
  angle at one speed, averaged over frequencies and the two outputs (dB).

The gains depend only on the nominal plant and the reference, so they are computed once; a batch
of true plants is then a batch of state matrices of shape (S, n, 4, 4), whose eigenvalues come
from :func:`refbike.dynamics.roots.eigvals` and whose frequency responses from one batched complex
solve. A :class:`MatchingProblem` is small and picklable, so it travels to Dask workers as is.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from refbike.dynamics.closed_loop import OUTPUTS, reference_loop
from refbike.dynamics.controllers import ModelMatching, SilController
from refbike.dynamics.matching import SolvedReference, solve_reference
from refbike.dynamics.parameters import REQUIRED_NAMES, ParameterSet
from refbike.dynamics.roots import eigvals
from refbike.dynamics.whipple import state_space

__all__ = [
    "METRICS",
    "DEFAULT_SPEEDS",
    "DEFAULT_FREQUENCIES_HZ",
    "DEFAULT_BODE_SPEED",
    "MatchingProblem",
    "build_problem",
    "paired_eigenvalue_error",
    "evaluate",
    "problem_from_values",
]

#: the two outputs of :func:`evaluate`, in column order, with units
METRICS: tuple[tuple[str, str], ...] = (("eigenvalue_error", "1/s"), ("bode_error", "dB"))
#: speeds of the speed-eigenvalue plots: the trials' range, 1.5 to 5 m/s
DEFAULT_SPEEDS: NDArray[np.float64] = np.round(np.arange(1.5, 5.0001, 0.1), 10)
#: frequencies of the Bode plots (Figure B-2 spans about 0.6 to 4 Hz), log-spaced, Hz
DEFAULT_FREQUENCIES_HZ: NDArray[np.float64] = np.geomspace(0.6, 4.0, 25)
#: speed of the Bode plots, m/s
DEFAULT_BODE_SPEED = 4.0

_CHUNK = 256  # rows scored at once by evaluate
_PERMUTATIONS = np.array(list(itertools.permutations(range(4))))  # (24, 4)


@dataclass(frozen=True)
class MatchingProblem:
    """Everything a worker needs to score a batch of true plants (picklable, a few kB).

    Attributes
    ----------
    base_values : dict of str to float
        The nominal plant's values (SI units); the true plant is these with some replaced.
    names : tuple of str
        The parameters a row of a sample matrix gives, in column order.
    speeds : ndarray, shape (n,)
        Speeds of the eigenvalue error, m/s.
    F, G : ndarray, shapes (n, 4) and (n, 2)
        The on-loop gains (model matching + SIL) at ``speeds``, designed from the nominal plant.
    ref_eigs : ndarray, shape (n, 4), complex
        Eigenvalues of reference + SIL at ``speeds``, 1/s.
    bode_speed : float
        m/s.
    frequencies_hz : ndarray, shape (m,)
    F_bode, G_bode : ndarray, shapes (4,) and (2,)
        The on-loop gains at ``bode_speed``.
    ref_gain_db : ndarray, shape (2, m)
        Reference + SIL gain from hand torque to lean rate (row 0) and fork angle (row 1), dB.
    """

    base_values: dict[str, float]
    names: tuple[str, ...]
    speeds: NDArray[np.float64]
    F: NDArray[np.float64]
    G: NDArray[np.float64]
    ref_eigs: NDArray[np.complex128]
    bode_speed: float
    frequencies_hz: NDArray[np.float64]
    F_bode: NDArray[np.float64]
    G_bode: NDArray[np.float64]
    ref_gain_db: NDArray[np.float64]


def _gain_db(A: NDArray[Any], b: NDArray[Any], frequencies_hz: NDArray[np.float64]) -> NDArray[np.float64]:
    """Gain (dB) from one input column ``b`` (..., 4) to lean rate and fork angle, shape (..., 2, m)."""
    s = 2j * np.pi * frequencies_hz  # (m,)
    eye = np.eye(4)
    lhs = s[:, None, None] * eye - A[..., None, :, :]  # (..., m, 4, 4)
    rhs = np.broadcast_to(b[..., None, :, None], lhs.shape[:-1] + (1,)).astype(complex)
    x = np.linalg.solve(lhs, rhs)[..., 0]  # (..., m, 4)
    rows = [OUTPUTS["lean_rate"], OUTPUTS["fork_angle"]]
    with np.errstate(divide="ignore"):
        return 20 * np.log10(np.abs(np.moveaxis(x[..., rows], -1, -2)))


def build_problem(
    plant: ParameterSet,
    reference: SolvedReference,
    sil: SilController,
    names: Sequence[str],
    speeds: ArrayLike = DEFAULT_SPEEDS,
    bode_speed: float = DEFAULT_BODE_SPEED,
    frequencies_hz: ArrayLike = DEFAULT_FREQUENCIES_HZ,
) -> MatchingProblem:
    """Precompute the nominal design's gains and the reference's eigenvalues and Bode gains.

    Parameters
    ----------
    plant : ParameterSet
        The nominal (measured) plant the controller is designed from.
    reference : SolvedReference
        The reference solved for ``plant``.
    sil : SilController
    names : sequence of str
        Parameters that the rows of a sample matrix perturb (column order).
    speeds : array_like, shape (n,)
        m/s.
    bode_speed : float
        m/s.
    frequencies_hz : array_like, shape (m,)
        Hz.

    Returns
    -------
    MatchingProblem
    """
    unknown = [n for n in names if n not in REQUIRED_NAMES or n == "g"]
    if unknown:
        raise ValueError(f"names: {', '.join(unknown)} cannot be perturbed (not a model parameter, or g)")
    v = np.asarray(speeds, dtype=float).reshape(-1)
    f = np.asarray(frequencies_hz, dtype=float).reshape(-1)
    if v.size == 0 or f.size == 0 or np.any(v <= 0) or np.any(f <= 0):
        raise ValueError("speeds and frequencies_hz must be non-empty and positive")
    controller = ModelMatching(plant, reference, sil)
    F, G = controller.gains(v)
    Fb, Gb = controller.gains(np.array([bode_speed]))
    ref = reference_loop(reference, sil)
    A_ref, _ = ref.matrices(v)
    A_rb, B_rb = ref.matrices(np.array([bode_speed]))
    return MatchingProblem(
        base_values={n: float(plant.values[n]) for n in REQUIRED_NAMES},
        names=tuple(names),
        speeds=v,
        F=F,
        G=G,
        ref_eigs=np.linalg.eigvals(A_ref),
        bode_speed=float(bode_speed),
        frequencies_hz=f,
        F_bode=Fb[0],
        G_bode=Gb[0],
        ref_gain_db=_gain_db(A_rb[0], B_rb[0][:, 1], f),
    )


def paired_eigenvalue_error(a: NDArray[np.complex128], b: NDArray[np.complex128]) -> NDArray[np.float64]:
    """Mean |a - b| over the last axis (4 eigenvalues) after the best pairing of ``b`` to ``a``.

    Parameters
    ----------
    a, b : ndarray, shape (..., 4), complex
        Eigenvalues, 1/s (broadcast together).

    Returns
    -------
    ndarray, shape (...)
        The smallest mean distance over all 24 pairings, 1/s.
    """
    a, b = np.broadcast_arrays(a, b)
    dist = np.abs(a[..., :, None] - b[..., None, :])  # (..., 4 of a, 4 of b)
    cost = dist[..., np.arange(4), _PERMUTATIONS].sum(-1)  # (..., 24)
    return cost.min(-1) / 4


def evaluate(problem: MatchingProblem, X: ArrayLike) -> NDArray[np.float64]:
    """Score true plants: one row of ``X`` per plant, columns the values of ``problem.names``.

    Parameters
    ----------
    problem : MatchingProblem
    X : array_like, shape (S, len(names))
        True parameter values, SI units.

    Returns
    -------
    ndarray, shape (S, 2)
        Eigenvalue error (1/s) and Bode error (dB) per row; NaN where the plant is degenerate.
    """
    X = np.atleast_2d(np.asarray(X, dtype=float))
    if X.shape[1] != len(problem.names):
        raise ValueError(f"X has {X.shape[1]} columns, the problem perturbs {len(problem.names)} parameters")
    out = np.full((X.shape[0], 2), np.nan)
    # blocks of _CHUNK rows keep the (rows, speeds, 24, 4) pairing temporaries in cache: one
    # block of 25,000 rows is five times slower per row than a hundred blocks of 250
    for start in range(0, X.shape[0], _CHUNK):
        block = slice(start, start + _CHUNK)
        try:
            out[block] = _score(problem, X[block])
        except np.linalg.LinAlgError:  # a singular mass matrix somewhere in the block
            for i in range(block.start, min(block.stop, X.shape[0])):
                try:
                    out[i] = _score(problem, X[i : i + 1])[0]
                except np.linalg.LinAlgError:
                    pass
    out[~np.all(np.isfinite(out), axis=-1)] = np.nan
    return out


def _score(problem: MatchingProblem, X: NDArray[np.float64]) -> NDArray[np.float64]:
    values: dict[str, Any] = dict(problem.base_values)
    for j, name in enumerate(problem.names):
        values[name] = X[:, j : j + 1]  # (S, 1): broadcasts against speeds
    with np.errstate(all="ignore"):
        A, B = state_space(values, problem.speeds)  # (S, n, 4, 4), (S, 1, 4, 2)
        b = B[..., :, 1:2]
        A_cl = A + b * problem.F[:, None, :]
        eig_err = paired_eigenvalue_error(problem.ref_eigs, eigvals(A_cl)).mean(-1)
        A_b, B_b = state_space(values, np.array([problem.bode_speed]))
        A_bcl = A_b[:, 0] + B_b[:, 0, :, 1:2] * problem.F_bode[None, None, :]
        gain = _gain_db(A_bcl, B_b[:, 0, :, 1] * problem.G_bode[1], problem.frequencies_hz)
        bode_err = np.abs(gain - problem.ref_gain_db).mean(axis=(-1, -2))
    return np.stack([eig_err, bode_err], axis=-1)


def problem_from_values(
    plant: ParameterSet,
    changed: Mapping[str, float],
    dependent: Sequence[str],
    solve_at: Any,
    sil: SilController,
    names: Sequence[str],
    **grid: Any,
) -> MatchingProblem:
    """Solve the reference, then :func:`build_problem` (keyword ``grid``: speeds, bode_speed, frequencies_hz)."""
    reference = solve_reference(plant, changed, dependent, solve_at)
    return build_problem(plant, reference, sil, names, **grid)
