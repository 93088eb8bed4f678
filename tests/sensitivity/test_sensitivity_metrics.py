"""The batched match metrics against the dynamics API's own loops, and the eigenvalue pairing."""

from __future__ import annotations

import numpy as np
import pytest

from refbike.dynamics.closed_loop import ClosedLoop, frequency_response, reference_loop
from refbike.dynamics.controllers import THESIS_SIL, ModelMatching
from refbike.dynamics.matching import solve_reference
from refbike.dynamics.parameters import ParameterSet
from refbike.sensitivity.metrics import build_problem, evaluate, paired_eigenvalue_error

DEPENDENT = ["IRyy", "IBxx", "IBxz", "IFyy", "zB"]


@pytest.fixture(scope="module")
def design(thesis_plant: ParameterSet):
    reference = solve_reference(thesis_plant, {"c": 0.0763}, DEPENDENT, "each_speed")
    names = tuple(thesis_plant.uncertainty)
    return thesis_plant, reference, THESIS_SIL, build_problem(thesis_plant, reference, THESIS_SIL, names)


def test_nominal_plant_matches_exactly(design) -> None:
    plant, _, _, problem = design
    x0 = np.array([plant[n] for n in problem.names])
    np.testing.assert_allclose(evaluate(problem, x0[None]), 0.0, atol=1e-9)


@pytest.mark.parametrize("name, value", [("IHzz", 0.1), ("IBxx", 1.0), ("c", 0.09), ("w", 1.05)])
def test_batched_errors_equal_the_dynamics_loops(design, name: str, value: float) -> None:
    plant, reference, sil, problem = design
    true_plant = plant.with_values({name: value})
    loop = ClosedLoop(true_plant, ModelMatching(plant, reference, sil))
    ref = reference_loop(reference, sil)
    eig_expected = paired_eigenvalue_error(
        np.linalg.eigvals(ref.matrices(problem.speeds)[0]), np.linalg.eigvals(loop.matrices(problem.speeds)[0])
    ).mean()
    got, want = frequency_response(loop, problem.bode_speed, problem.frequencies_hz), frequency_response(ref, problem.bode_speed, problem.frequencies_hz)
    bode_expected = np.mean([np.abs(got.gain_db[k] - want.gain_db[k]).mean() for k in ("lean_rate", "fork_angle")])
    x = np.array([true_plant[n] for n in problem.names])
    # the perturbed row sits among nominal rows: batching must not mix rows
    X = np.stack([np.array([plant[n] for n in problem.names]), x, x])
    Y = evaluate(problem, X)
    assert Y[0] == pytest.approx([0, 0], abs=1e-9)
    assert Y[1, 0] == pytest.approx(eig_expected, rel=1e-7)
    assert Y[1, 1] == pytest.approx(bode_expected, rel=1e-7)
    assert Y[1, 0] > 1e-3 and Y[1, 1] > 1e-3
    np.testing.assert_array_equal(Y[1], Y[2])


def test_pairing_ignores_order_and_finds_the_best_assignment() -> None:
    a = np.array([-1 + 2j, -1 - 2j, -5.0, -0.5])
    b = a[[3, 0, 2, 1]] + np.array([0.1, 0.2j, -0.3, 0.0])
    assert paired_eigenvalue_error(a, a[::-1]) == pytest.approx(0.0)
    assert paired_eigenvalue_error(a, b) == pytest.approx((0.1 + 0.2 + 0.3) / 4)
    # sorting by real part would pair -0.5 with -0.4 and the complex pair crosswise; assignment does not
    batch = paired_eigenvalue_error(a[None, None], np.stack([a, b])[:, None])
    assert batch.shape == (2, 1)


def test_wrong_width_is_refused(design) -> None:
    *_, problem = design
    with pytest.raises(ValueError, match="columns"):
        evaluate(problem, np.zeros((2, len(problem.names) + 1)))
