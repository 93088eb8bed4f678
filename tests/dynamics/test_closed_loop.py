"""Controllers and closed loops: SIL weave, matching on = reference + SIL, Bode, gain tables."""

import numpy as np
import pytest

from refbike.dynamics.closed_loop import frequency_response, off_loop, on_loop, reference_loop
from refbike.dynamics.controllers import THESIS_SIL, ModelMatching, SilController, matching_gains
from refbike.dynamics.gain_table import build_gain_table, weave_interpolation_error
from refbike.dynamics.matching import solve_reference
from refbike.dynamics.modes import eigen_bands, eigen_sweep
from refbike.dynamics.parameters import ParameterSet

DEP = ["IRyy", "IBxx", "IBxz", "IFyy", "zB"]
SIL = THESIS_SIL
GRID = np.linspace(0.5, 9.0, 35)


@pytest.fixture(scope="module", params=["each_speed", 5.0])
def reference(request, thesis_plant):
    return solve_reference(thesis_plant, {"c": 0.0763}, DEP, request.param)


def test_plant_plus_sil_weave_matches_the_brief(thesis_plant):
    sweep = eigen_sweep(off_loop(thesis_plant, SIL), np.linspace(1.0, 6.0, 101))
    want = {1.5: -3.389 + 5.527j, 2.0: -2.770 + 7.216j, 3.0: -2.445 + 8.997j, 4.0: -2.194 + 9.614j, 5.0: -1.911 + 9.412j}
    for v, z in want.items():
        got = sweep.modes["weave"][np.argmin(np.abs(sweep.speeds - v))]
        assert got == pytest.approx(z, abs=1.5e-3), v
    # at 1.5 m/s the other complex pair is not the weave
    eigs = np.linalg.eigvals(off_loop(thesis_plant, SIL)(np.array([1.5]))[0])
    assert np.any(np.abs(eigs - (-1.41 + 2.25j)) < 0.01)


def test_matching_on_equals_reference_plus_sil(thesis_plant, reference):
    on = np.sort_complex(np.linalg.eigvals(on_loop(thesis_plant, reference, SIL)(GRID)))
    ref = np.sort_complex(np.linalg.eigvals(reference_loop(reference, SIL)(GRID)))
    if reference.solve_at == "each_speed":
        np.testing.assert_allclose(on, ref, rtol=0, atol=1e-8)
    else:
        # a reference solved at one speed is only exact there
        assert not np.allclose(on, ref, atol=1e-3)
        on5 = np.sort_complex(np.linalg.eigvals(on_loop(thesis_plant, reference, SIL)(np.array([5.0]))))
        ref5 = np.sort_complex(np.linalg.eigvals(reference_loop(reference, SIL)(np.array([5.0]))))
        np.testing.assert_allclose(on5, ref5, atol=1e-8)


def test_matching_gains_zero_when_reference_is_plant(thesis_plant):
    F, G = matching_gains(thesis_plant, dict(thesis_plant.values), [1.0, 4.0])
    np.testing.assert_allclose(F, 0, atol=1e-12)
    np.testing.assert_allclose(G, [[0, 1], [0, 1]], atol=1e-12)


def test_sil_gains_switch_at_v_avg():
    F = SIL.feedback([2.0, 6.5, 8.0])
    np.testing.assert_allclose(F[0], [0, 0, 2.0 * 4.5, 0])
    np.testing.assert_allclose(F[1], [0, 0, 0, 0])
    np.testing.assert_allclose(F[2], [0.7 * 1.5, 0, 0, 0])
    with pytest.raises(ValueError, match="sil.k_low"):
        SilController(6.5, -1.0, 0.7)


def test_frequency_response_against_direct_evaluation(thesis_plant, reference):
    loop = on_loop(thesis_plant, reference, SIL)
    freqs = np.array([1.0, 2.0, 3.0])
    fr = frequency_response(loop, 4.0, freqs)
    A, B = loop.matrices(np.array([4.0]))
    for i, f in enumerate(freqs):
        h = np.linalg.solve(2j * np.pi * f * np.eye(4) - A[0], B[0][:, 1])
        assert fr.gain_db["lean_rate"][i] == pytest.approx(20 * np.log10(abs(h[2])), abs=1e-9)
        assert fr.gain_db["fork_angle"][i] == pytest.approx(20 * np.log10(abs(h[1])), abs=1e-9)
    # on the matched loop the Bode equals the reference's
    ref_fr = frequency_response(reference_loop(reference, SIL), 4.0, freqs)
    if reference.solve_at == "each_speed":
        np.testing.assert_allclose(fr.gain_db["lean_rate"], ref_fr.gain_db["lean_rate"], atol=1e-9)


def test_gain_table_meets_one_percent(thesis_plant, reference):
    controller = ModelMatching(thesis_plant, reference, SIL)
    table = build_gain_table(thesis_plant, controller, 1.0, 8.0, tolerance=0.01)
    assert table.weave_error_bound < 0.01
    assert 6.5 in table.speeds  # the SIL switch is a row
    # independent check on a grid the builder never saw
    err = weave_interpolation_error(thesis_plant, controller, table, np.linspace(1.0, 8.0, 997) + 0.0013)
    assert np.max(err[:-1]) < 0.01
    # a deliberately coarse table does not
    coarse = type(table)(table.speeds[[0, -1]], table.F_total[[0, -1]], table.G[[0, -1]])
    assert np.max(weave_interpolation_error(thesis_plant, controller, coarse, np.linspace(1, 8, 50))) > 0.01


def test_eigen_bands_contain_nominal_and_widen_with_uncertainty(thesis_plant):
    speeds = np.linspace(2, 6, 5)
    bands = eigen_bands(thesis_plant, speeds, n_samples=200)
    w = bands.nominal["weave"]
    assert np.all(bands.lower["weave"].real <= w.real) and np.all(w.real <= bands.upper["weave"].real)
    narrow = eigen_bands(ParameterSet(values=thesis_plant.values), speeds, n_samples=50)
    np.testing.assert_allclose(narrow.upper["weave"].real, narrow.lower["weave"].real, atol=1e-12)
