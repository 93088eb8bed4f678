"""The benchmark model against Meijaard et al. (2007): matrices, Table 2 eigenvalues, speeds."""

import numpy as np
import pytest

from refbike.dynamics.modes import eigen_sweep
from refbike.dynamics.whipple import benchmark_matrices, state_space

M = [[80.81722, 2.31941332208709], [2.31941332208709, 0.29784188199686]]
C1 = [[0, 33.86641391492494], [-0.85035641456978, 1.68540397397560]]
K0 = [[-80.95, -2.59951685249872], [-2.59951685249872, -0.80329488458618]]
K2 = [[0, 76.59734589573222], [0, 2.65431523794604]]

# Table 2 of Meijaard et al. (2007), v = 0..10 m/s: capsize, weave (upper), castor; at v = 0 the
# "weave" entries are the two positive real roots.
CAPSIZE = [-3.13164324790656, -3.13423125066578, -3.07158645641514, -2.63366137253667, -1.42944427361326,
           -0.32286642900409, -0.00406690076970, 0.10268170574766, 0.14327879765713, 0.15790184030917,
           0.16105338653172]
WEAVE = [None, 3.52696170990070 + 0.8077402751993j, 2.68234517512745 + 1.68066296590675j,
         1.70675605663975 + 2.31582447384325j, 0.41325331521125 + 3.07910818603206j,
         -0.77534188219585 + 4.46486771378823j, -1.52644486584142 + 5.87673060598709j,
         -2.13875644258362 + 7.19525913329805j, -2.69348683581097 + 8.46037971396931j,
         -3.21675402252485 + 9.69377351531791j, -3.72016840437287 + 10.90681139476287j]
CASTOR = [-5.53094371765393, -7.11008014637442, -8.67387984831735, -10.35101467245920, -12.15861426576450,
          -14.07838969279820, -16.08537123098030, -18.15788466125262, -20.27940894394569, -22.43788559040858,
          -24.62459635017404]


def test_matrices_match_the_paper_to_1e_12(benchmark):
    m = benchmark_matrices(benchmark)
    for got, want in ((m.M, M), (m.C1, C1), (m.K0, K0), (m.K2, K2)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_table_2_eigenvalues_to_1e_10(benchmark):
    sweep = eigen_sweep(benchmark, np.arange(11.0))
    assert sorted(sweep.labels) == ["capsize", "castor", "weave", "weave"]
    np.testing.assert_allclose(sweep.modes["capsize"], CAPSIZE, rtol=0, atol=1e-10)
    np.testing.assert_allclose(sweep.modes["castor"], CASTOR, rtol=0, atol=1e-10)
    np.testing.assert_allclose(sweep.modes["weave"][1:], WEAVE[1:], rtol=0, atol=1e-10)
    # at standstill the weave pair is the two positive real roots
    assert np.isnan(sweep.modes["weave"][0])
    weave_tracks = sweep.eigenvalues[0, [k for k, lab in enumerate(sweep.labels) if lab == "weave"]]
    np.testing.assert_allclose(np.sort(weave_tracks.real), [3.13164324790656, 5.53094371765393], atol=1e-10)


def test_critical_speeds_to_1e_8(benchmark):
    sweep = eigen_sweep(benchmark, np.linspace(0, 10, 41))
    assert sweep.weave_speed == pytest.approx(4.29238253634111, abs=1e-8)
    assert sweep.capsize_speed == pytest.approx(6.02426201538837, abs=1e-8)
    # the weave frequency at the weave speed (Table 2, part a)
    z = np.linalg.eigvals(state_space(benchmark, [sweep.weave_speed])[0][0])
    assert np.max(np.abs(z.imag)) == pytest.approx(3.43503384866144, abs=1e-8)


def test_coarse_grid_is_tracked_as_well_as_a_fine_one(benchmark):
    coarse = eigen_sweep(benchmark, [0.0, 5.0, 10.0])
    np.testing.assert_allclose(coarse.modes["castor"], [CASTOR[0], CASTOR[5], CASTOR[10]], atol=1e-10)
    assert coarse.weave_speed == pytest.approx(4.29238253634111, abs=1e-8)


def test_state_space_is_vectorised_over_parameters_and_speeds(benchmark):
    values = dict(benchmark.values)
    values["IBxx"] = np.array([[9.2], [10.0]])
    A, B = state_space(values, np.array([1.0, 5.0]))
    assert A.shape == (2, 2, 4, 4) and B.shape == (2, 1, 4, 2)
    A_single, _ = state_space(benchmark, [5.0])
    np.testing.assert_allclose(A[0, 1], A_single[0], atol=1e-14)
    assert not np.allclose(A[1, 1], A_single[0])
