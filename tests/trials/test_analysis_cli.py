"""``refbike analyze`` end to end on the thesis manifest, and analysis of plain arrays."""

from __future__ import annotations

import json

import numpy as np
import pytest

from refbike.cli import main
from refbike.trials.analysis import analyse_recording
from refbike.trials.frequency_response import identify_frequency, sine_fit_response
from refbike.trials.recording import Recording, TrialMetadata
from refbike.trials.windows import Window


def test_analyze_cli_contract(thesis_dir, capsys):
    assert main(["analyze", "--manifest", str(thesis_dir / "experiment.json"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["trials"]) == 47
    impulse = [t for t in doc["trials"] if t["kind"] == "impulse"]
    sine = [t for t in doc["trials"] if t["kind"] == "sine"]
    assert len(impulse) == 16 and len(sine) == 31
    for t in impulse:
        assert {"file", "kind", "controller", "speed_mps", "weave"} <= set(t)
        for w in t["weave"]:
            assert {"sigma", "omega", "window", "ci95"} <= set(w)
    entry = impulse[0]["weave"][0]
    assert -4 < entry["sigma"] < 0 and 5 < entry["omega"] < 10
    for t in sine:
        for b in t["bode"]:
            assert {"frequency_hz", "lean_rate_db", "fork_angle_db", "window"} <= set(b)
            assert abs(b["frequency_hz"] - t["frequency_hz"]) < 0.2 * t["frequency_hz"]


def test_analyze_cli_error_names_the_field(thesis_dir, tmp_path, capsys):
    bad = tmp_path / "m.json"
    bad.write_text(json.dumps({"plant": str(thesis_dir / "plant.json"), "controller": {"sil": {"v_avg": 6.5, "k_low": 2}},
                               "trials": []}))
    assert main(["analyze", "--manifest", str(bad), "--json"]) == 2
    assert "controller.sil.k_high" in capsys.readouterr().err


def test_simulated_sine_response_like_a_recording():
    fs, f = 100.0, 1.7
    t = np.arange(2000) / fs
    rng = np.random.default_rng(2)
    u = 0.8 * np.sin(2 * np.pi * f * t) + rng.normal(0, 0.02, t.size)
    gain, phase = 0.35, np.deg2rad(-60)
    y = gain * 0.8 * np.sin(2 * np.pi * f * t + phase) + rng.normal(0, 0.01, t.size)
    f_hat = identify_frequency(t, u, 1.6)
    point = sine_fit_response(t, u, y, f_hat)
    assert f_hat == pytest.approx(f, rel=1e-3)
    assert point.gain == pytest.approx(gain, rel=0.02)
    assert point.phase_deg == pytest.approx(-60, abs=1.5)
    assert point.gain_db_std < 0.2
    rec = Recording.from_arrays(fs, TrialMetadata(kind="sine", frequency_hz=1.6), hand_torque=u, lean_rate=y,
                                fork_angle=y / 3)
    result = analyse_recording(rec, [Window(start=100, stop=100 + int(round(10 * fs / f)), kind="sine")])
    assert result.bode[0]["lean_rate_db"] == pytest.approx(20 * np.log10(gain), abs=0.2)
    assert result.bode[0]["fork_angle_db"] - result.bode[0]["lean_rate_db"] == pytest.approx(20 * np.log10(1 / 3), abs=0.05)
