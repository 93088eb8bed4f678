"""The slip model: it must collapse onto the benchmark Whipple model, and slip must show."""

from __future__ import annotations

import numpy as np
import pytest

from refbike.dynamics.tyres import lateral_matrices, slip_state_space, whipple_reduction
from refbike.dynamics.whipple import benchmark_matrices, state_space


def _random_bicycle(benchmark, rng):
    """The benchmark bicycle with every geometric and inertial parameter moved by up to 20 %."""
    changes = {k: benchmark[k] * rng.uniform(0.8, 1.2) for k in
               ("w", "c", "lam", "rR", "mR", "IRxx", "IRyy", "xB", "zB", "mB", "IBxx", "IBxz", "IBzz",
                "xH", "zH", "mH", "IHxx", "IHzz", "rF", "mF", "IFxx", "IFyy")}
    return benchmark.with_values(changes, name="random")


@pytest.mark.parametrize("seed", [None, 1, 2, 3])
def test_no_slip_constraints_give_the_benchmark_matrices(benchmark, seed):
    # M4 and G hold every inertia and gyroscopic term: imposing the constraints must give back
    # Meijaard et al.'s M, C1 and K2 (K0 is taken over, so it is not part of the check)
    bike = benchmark if seed is None else _random_bicycle(benchmark, np.random.default_rng(seed))
    reduced = whipple_reduction(lateral_matrices(bike))
    ref = benchmark_matrices(bike)
    for name in ("M", "C1", "K2"):
        np.testing.assert_allclose(getattr(reduced, name), getattr(ref, name), rtol=0, atol=1e-12, err_msg=name)


def test_lateral_matrices_are_physical(benchmark):
    lat = lateral_matrices(benchmark)
    np.testing.assert_allclose(lat.M4, lat.M4.T, atol=1e-14)
    assert np.all(np.linalg.eigvalsh(lat.M4) > 0)
    np.testing.assert_allclose(lat.G, -lat.G.T, atol=1e-14)
    m_total = sum(benchmark[k] for k in ("mR", "mB", "mH", "mF"))
    assert lat.M4[0, 0] == pytest.approx(m_total)
    assert lat.N_R + lat.N_F == pytest.approx(m_total * benchmark["g"])


@pytest.mark.parametrize("v", [2.0, 4.3, 6.0])
def test_stiff_tyres_recover_the_whipple_eigenvalues(benchmark, v):
    A, _ = state_space(benchmark, [v])
    whipple = np.linalg.eigvals(A[0])
    slip = np.linalg.eigvals(slip_state_space(benchmark, v, 1e-4, 1e4)[0])
    for lam in whipple:
        assert np.min(np.abs(slip - lam)) < 2e-3 * max(1.0, abs(lam))
    # the four tyre modes are far away
    assert np.sum(slip.real < -1000) == 4


def test_compliant_tyres_leave_the_weave_less_damped(benchmark):
    # compliant tyres leave the benchmark's open-loop weave less damped than rigid ones
    # (-0.78 1/s rigid, about -0.6 with slip at 5 m/s)
    A, _ = state_space(benchmark, [5.0])
    def weave(eigs):
        eigs = eigs[eigs.imag > 0.5]
        return eigs[np.argmin(np.abs(eigs.imag - 5.0))]
    rigid = weave(np.linalg.eigvals(A[0]))
    soft = [weave(np.linalg.eigvals(slip_state_space(benchmark, 5.0, s, 14.0)[0])) for s in (0.05, 0.15, 0.3)]
    assert all(w.real > rigid.real + 0.15 for w in soft)
    assert all(abs(w.imag - rigid.imag) < 0.3 for w in soft)


def test_bad_tyre_inputs_are_refused(benchmark):
    with pytest.raises(ValueError, match="speed"):
        slip_state_space(benchmark, 0.0, 0.2, 14.0)
    with pytest.raises(ValueError, match="relaxation_length"):
        slip_state_space(benchmark, 3.0, -0.1, 14.0)
    with pytest.raises(ValueError, match="cornering_stiffness"):
        slip_state_space(benchmark, 3.0, 0.2, 0.0)
