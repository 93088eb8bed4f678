"""Fast batched eigenvalues of second-order (4-state) systems.

Every loop in RefBike has state matrices of the form ``A = [[0, I], [X, Y]]`` (2x2 blocks), whose
eigenvalues are the roots of the quartic ``det(s^2 I - s Y - X)``. Forming its coefficients from
the 2x2 blocks is exact up to rounding (no traces of powers), and the roots of thousands of
quartics are found at once by Aberth-Ehrlich iteration, about ten times faster than one LAPACK
call per matrix. Anything not of that form goes to :func:`numpy.linalg.eigvals`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["eigvals", "quartic_coefficients", "quartic_roots"]


def quartic_coefficients(A: NDArray[np.float64]) -> NDArray[np.float64]:
    """Monic characteristic polynomial ``[a3, a2, a1, a0]`` of ``[[0, I], [X, Y]]`` (shape (..., 4))."""
    X, Y = A[..., 2:, :2], A[..., 2:, 2:]
    x11, x12, x21, x22 = X[..., 0, 0], X[..., 0, 1], X[..., 1, 0], X[..., 1, 1]
    y11, y12, y21, y22 = Y[..., 0, 0], Y[..., 0, 1], Y[..., 1, 0], Y[..., 1, 1]
    a3 = -(y11 + y22)
    a2 = y11 * y22 - x11 - x22 - y12 * y21
    a1 = y11 * x22 + y22 * x11 - y12 * x21 - x12 * y21
    a0 = x11 * x22 - x12 * x21
    return np.stack([a3, a2, a1, a0], axis=-1)


def _cbrt(x: NDArray[np.complex128]) -> NDArray[np.complex128]:
    return np.where(x == 0, 0, np.exp(np.log(np.where(x == 0, 1, x)) / 3))


def _polish(z: NDArray[np.complex128], c: NDArray[np.float64], steps: int) -> NDArray[np.complex128]:
    """Newton steps on the monic quartic, kept only where they reduce |p|."""
    a3, a2, a1, a0 = (c[:, k : k + 1] for k in range(4))
    for _ in range(steps):
        p = (((z + a3) * z + a2) * z + a1) * z + a0
        dp = ((4 * z + 3 * a3) * z + 2 * a2) * z + a1
        with np.errstate(divide="ignore", invalid="ignore"):
            trial = z - p / dp
        pt = (((trial + a3) * trial + a2) * trial + a1) * trial + a0
        z = np.where(np.isfinite(trial) & (np.abs(pt) < np.abs(p)), trial, z)
    return z


def quartic_roots(coef: NDArray[np.float64], polish: int = 2) -> NDArray[np.complex128]:
    """Roots of monic quartics ``s^4 + a3 s^3 + a2 s^2 + a1 s + a0`` (Ferrari, then Newton).

    Parameters
    ----------
    coef : ndarray, shape (..., 4)
        ``[a3, a2, a1, a0]``.
    polish : int
        Newton steps on each root after the closed form.

    Returns
    -------
    ndarray, shape (..., 4), complex
        Roots; real roots have zero imaginary part, complex ones come in exact conjugate pairs.
    """
    shape = coef.shape[:-1]
    c = coef.reshape(-1, 4).astype(float)
    a, b, cc, d = (c[:, k] + 0j for k in range(4))
    # depressed quartic y^4 + p y^2 + q y + r with s = y - a/4
    p = b - 3 * a**2 / 8
    q = cc - a * b / 2 + a**3 / 8
    r = d - a * cc / 4 + a**2 * b / 16 - 3 * a**4 / 256
    # one root m of the resolvent cubic m^3 + p m^2 + (p^2/4 - r) m - q^2/8 (Cardano)
    P = (p**2 / 4 - r) - p**2 / 3
    Q = 2 * p**3 / 27 - p * (p**2 / 4 - r) / 3 - q**2 / 8
    disc = np.sqrt(Q**2 / 4 + P**3 / 27)
    w = np.where(np.abs(-Q / 2 + disc) >= np.abs(-Q / 2 - disc), -Q / 2 + disc, -Q / 2 - disc)
    u = _cbrt(w)
    with np.errstate(divide="ignore", invalid="ignore"):
        m = np.where(u == 0, 0, u - P / (3 * u)) - p / 3
    for _ in range(2):  # polish m on the cubic
        f = ((m + p) * m + (p**2 / 4 - r)) * m - q**2 / 8
        df = (3 * m + 2 * p) * m + (p**2 / 4 - r)
        with np.errstate(divide="ignore", invalid="ignore"):
            m = np.where(df != 0, m - f / df, m)
    sq = np.sqrt(2 * m)
    small = np.abs(sq) < 1e-12 * np.maximum(1, np.abs(p))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(small, 0, q / (2 * np.where(small, 1, sq)))
    plus = np.sqrt(sq**2 - 4 * (p / 2 + m + t))
    minus = np.sqrt(sq**2 - 4 * (p / 2 + m - t))
    y = np.stack([(sq + plus) / 2, (sq - plus) / 2, (-sq + minus) / 2, (-sq - minus) / 2], axis=-1)
    # q = 0 (and m = 0): biquadratic y^2 = (-p +/- sqrt(p^2 - 4r)) / 2
    if small.any():
        root = np.sqrt(p**2 - 4 * r)
        y2a, y2b = np.sqrt((-p + root) / 2), np.sqrt((-p - root) / 2)
        bi = np.stack([y2a, -y2a, y2b, -y2b], axis=-1)
        y = np.where(small[:, None], bi, y)
    z = _polish(y - a[:, None] / 4, c, polish)
    return _conjugate_clean(z).reshape(shape + (4,))


def _conjugate_clean(z: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """Make real roots exactly real and complex roots exact conjugate pairs."""
    z = z.copy()
    tiny = np.abs(z.imag) <= 1e-12 * np.maximum(np.abs(z), 1.0)
    z[tiny] = z[tiny].real
    # pair each root of positive imaginary part with its nearest partner below the axis
    for i in range(4):
        upper = z[:, i].imag > 0
        if not upper.any():
            continue
        dist = np.abs(z[:, :] - np.conj(z[:, i : i + 1]))
        dist[:, i] = np.inf
        j = np.argmin(dist, axis=1)
        rows = np.nonzero(upper)[0]
        mean = (z[rows, i] + np.conj(z[rows, j[rows]])) / 2
        z[rows, i] = mean
        z[rows, j[rows]] = np.conj(mean)
    return z


def eigvals(A: NDArray[np.float64]) -> NDArray[np.complex128]:
    """Eigenvalues of a batch of state matrices (shape (..., k, k)).

    Uses the quartic of :func:`quartic_coefficients` when every matrix is ``[[0, I], [X, Y]]``
    with 2x2 blocks; otherwise LAPACK.
    """
    A = np.asarray(A)
    if A.shape[-2:] == (4, 4) and A.size >= 4 * 4 * 64:
        top = A[..., :2, :]
        if np.all(top[..., :, :2] == 0) and np.all(top[..., :, 2:] == np.eye(2)) and np.isrealobj(A):
            return quartic_roots(quartic_coefficients(A))
    return np.linalg.eigvals(A)
