"""The batched quartic eigenvalue path agrees with LAPACK, including awkward cases."""

import numpy as np
import pytest

from refbike.dynamics.roots import eigvals, quartic_coefficients, quartic_roots


def second_order(lower: np.ndarray) -> np.ndarray:
    A = np.zeros(lower.shape[:-2] + (4, 4))
    A[..., 0, 2] = A[..., 1, 3] = 1.0
    A[..., 2:, :] = lower
    return A


@pytest.mark.parametrize("scale", [0.1, 1.0, 30.0])
def test_random_second_order_systems(scale):
    rng = np.random.default_rng(7)
    A = second_order(rng.normal(size=(2000, 2, 4)) * scale)
    ours = np.sort_complex(eigvals(A))
    lapack = np.sort_complex(np.linalg.eigvals(A))
    np.testing.assert_allclose(ours, lapack, rtol=1e-9, atol=1e-9 * scale)


def test_exact_pairs_and_reals():
    # (s^2 + 1)(s + 2)(s + 3): q = 0 after depression is not required; pure biquadratic too
    roots = quartic_roots(np.array([[5.0, 7.0, 5.0, 6.0], [0.0, -5.0, 0.0, 4.0]]))
    np.testing.assert_allclose(np.sort_complex(roots[0]), np.sort_complex([-3, -2, 1j, -1j]), atol=1e-12)
    np.testing.assert_allclose(np.sort_complex(roots[1]), [-2, -1, 1, 2], atol=1e-12)
    assert np.all(roots[1].imag == 0)
    upper = roots[0][roots[0].imag > 0]
    assert np.conj(upper[0]) in roots[0]  # exact conjugate partner


def test_other_matrices_fall_back_to_lapack():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(100, 4, 4))
    np.testing.assert_allclose(np.sort_complex(eigvals(A)), np.sort_complex(np.linalg.eigvals(A)), atol=1e-12)


def test_coefficients_are_the_characteristic_polynomial():
    rng = np.random.default_rng(5)
    A = second_order(rng.normal(size=(10, 2, 4)))
    for a, c in zip(A, quartic_coefficients(A)):
        np.testing.assert_allclose(np.poly(a)[1:], c, atol=1e-12)
