"""The report's comparison block: measured values beside both models' predictions."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from refbike.diagnosis.observations import BodeObservation, Observations, WeaveObservation
from refbike.diagnosis.predict import Prediction
from refbike.diagnosis.report import comparison


def _obs() -> Observations:
    weave = (WeaveObservation("sil", 2.0, -2.0, 7.0, 100, 0.5, "a"), WeaveObservation("sil", 2.0, -2.4, 7.2, 100, 0.5, "b"),
             WeaveObservation("mm", 3.0, -1.0, 6.0, 100, 0.5, "c"))
    bode = (BodeObservation("mm", 4.0, 1.5, -3.0, -10.0, 0.4, "d"),)
    return Observations(weave, bode, np.array([2.0, 2.0, 3.0, 4.0]), np.array([2.0, 2.0, 3.0, 4.0]),
                        {"sigma": 0.2, "omega": 0.15, "bode_db": 0.5, "speed": 0.01})


def _pred(shift: float) -> Prediction:
    return Prediction(np.array([-3.0, -3.0, -2.0]) + shift, np.array([8.0, 8.0, 7.0]) - shift,
                      np.array([-5.0]) + shift, np.array([-12.0]) + shift, np.array([2.0, 2.0, 3.0, 4.0]))


def test_comparison_groups_conditions_and_keeps_both_models() -> None:
    out = comparison(_obs(), _pred(0.0), _pred(0.8))
    mm, sil = out["weave"]  # sorted by controller, then speed
    assert (mm["controller"], mm["speed_mps"], mm["n"]) == ("mm", 3.0, 1)
    assert (sil["controller"], sil["speed_mps"], sil["n"]) == ("sil", 2.0, 2)
    assert sil["sigma"] == pytest.approx(-2.2)
    assert sil["sigma_std"] == pytest.approx(np.std([-2.0, -2.4], ddof=1))
    assert mm["sigma_std"] == 0.2  # one trial: the pooled scatter
    assert sil["nominal"] == {"sigma": pytest.approx(-3.0), "omega": pytest.approx(8.0)}
    assert sil["best"] == {"sigma": pytest.approx(-2.2), "omega": pytest.approx(7.2)}
    (b,) = out["bode"]
    assert b["frequency_hz"] == 1.5 and b["lean_rate_db"] == -3.0
    assert b["nominal"]["lean_rate_db"] == pytest.approx(-5.0) and b["best"]["fork_angle_db"] == pytest.approx(-11.2)


def test_frequency_bands_are_contiguous_and_cover_every_bode_window() -> None:
    from refbike.diagnosis.held_out import frequency_bands as _frequency_bands
    freqs = [2.5, 1.0, 3.0, 1.5, 2.0, 1.2, 2.8, 1.7, 2.2]
    bode = tuple(BodeObservation("sil" if i % 2 else "mm", 4.0, f, -10.0, -20.0, 0.5, f"{i}") for i, f in enumerate(freqs))
    obs = Observations((), bode, np.full(9, 4.0), np.full(9, 4.0), {"sigma": 0.1, "omega": 0.1, "bode_db": 0.5, "speed": 0.01})
    bands = _frequency_bands(obs)
    assert len(bands) == 4 and sorted(i for b in bands for i in b) == list(range(9))
    tops = [max(freqs[i] for i in b) for b in bands]
    bottoms = [min(freqs[i] for i in b) for b in bands]
    assert all(t < b for t, b in zip(tops, bottoms[1:]))  # bands do not overlap
    assert _frequency_bands(dataclasses.replace(obs, bode=bode[:3])) == []  # too few windows to hold any out


def test_a_phase_lag_is_located() -> None:
    # lean-rate phases 10 deg behind the model at every frequency, gains and fork phases on it
    from refbike.diagnosis.localise import localise
    freqs = [1.0, 1.5, 2.0, 2.5, 3.0]
    bode = tuple(BodeObservation("mm", 4.0, f, -10.0, -20.0, 0.5, f"{f}", lean_rate_deg=170.0 - 10 * f,
                                 fork_angle_deg=-90.0) for f in freqs)
    obs = Observations((), bode, np.full(5, 4.0), np.full(5, 4.0),
                       {"sigma": 0.1, "omega": 0.1, "bode_db": 0.25, "bode_deg": 1.5, "speed": 0.01})
    pred = Prediction(np.empty(0), np.empty(0), np.full(5, -10.0), np.full(5, -20.0), np.full(5, 4.0),
                      np.array([180.0 - 10 * f for f in freqs]) - 360 * (np.arange(5) % 2), np.full(5, -90.0))
    found = localise(obs, pred)
    assert [m["observable"] for m in found] == ["lean_rate_phase"]
    assert found[0]["size"] == pytest.approx(-10.0) and found[0]["where"] == "1-3 Hz"


def test_comparison_phases_are_circular_means() -> None:
    # two windows at 179 and -179 deg average to 180, not 0; without phases the fields are None
    bode = (BodeObservation("sil", 4.0, 2.0, -10.0, -20.0, 0.5, "a", lean_rate_deg=179.0, fork_angle_deg=-10.0),
            BodeObservation("sil", 4.0, 2.0, -10.0, -20.0, 0.5, "b", lean_rate_deg=-179.0, fork_angle_deg=-20.0))
    obs = Observations((), bode, np.full(2, 4.0), np.full(2, 4.0),
                       {"sigma": 0.1, "omega": 0.1, "bode_db": 0.5, "bode_deg": 3.0, "speed": 0.01})
    with_phase = Prediction(np.empty(0), np.empty(0), np.full(2, -10.0), np.full(2, -20.0), np.full(2, 4.0),
                            np.array([170.0, 170.0]), np.array([-15.0, -15.0]))
    without = Prediction(np.empty(0), np.empty(0), np.full(2, -10.0), np.full(2, -20.0), np.full(2, 4.0))
    (b,) = comparison(obs, without, with_phase)["bode"]
    assert abs(b["lean_rate_deg"]) == pytest.approx(180.0) and b["fork_angle_deg"] == pytest.approx(-15.0)
    assert b["best"]["lean_rate_deg"] == pytest.approx(170.0) and b["nominal"]["lean_rate_deg"] is None
    assert b["scatter_deg"] == 3.0


def test_phase_scatter_pools_repeated_windows_across_the_wrap() -> None:
    # three windows of one file at 179, -179 and 178 deg spread by ~1.5 deg, not 200; a window
    # without a measured phase is left out rather than spoiling its file's reference
    from refbike.diagnosis.observations import _bode_scatter
    nan = float("nan")
    rows = [(nan, nan), (179.0, -10.0), (-179.0, -11.0), (178.0, -9.0), (10.0, 20.0), (12.0, 21.0)]
    bode = tuple(BodeObservation("sil", 4.0, 2.0, -10.0, -20.0, 0.5, "a" if i < 4 else "b", lean_rate_deg=lean,
                                 fork_angle_deg=fork) for i, (lean, fork) in enumerate(rows))
    assert 0.5 < _bode_scatter(bode, phase=True) < 3.0
