"""``refbike compensate`` and ``refbike validate`` (contract section 3)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from refbike.cli import main

#: a diagnosis report in the contract's form (section 4): what a lab member would hand over
REPORT = {"verdict": "explained", "mismatch": [], "fit": {}, "ranking": [{"label": "fork_encoder_scale + speed_sensor_calibration",
          "effects": [{"effect": "fork_encoder_scale", "parameters": {"s": 0.82}, "ci95": {"s": [0.8, 0.84]}},
                      {"effect": "speed_sensor_calibration", "parameters": {"slope": 1.062, "offset": -0.12},
                       "ci95": {"slope": [1.055, 1.07], "offset": [-0.14, -0.1]}}]}]}

#: the kind of model the diagnosis finds on the thesis recordings (five effects)
THESIS_LIKE = {"verdict": "explained", "ranking": [{"label": "thesis-like", "effects": [
    {"effect": "speed_sensor_calibration", "parameters": {"slope": 1.062, "offset": -0.12}},
    {"effect": "steer_coulomb_friction", "parameters": {"tau": 0.33}},
    {"effect": "fork_encoder_scale", "parameters": {"s": 0.816}},
    {"effect": "parameter_error", "parameters": {"xB": 0.537}},
    {"effect": "control_delay", "parameters": {"tau": 0.0075}}]}]}


def _run(capsys, *argv):
    code = main(list(argv) + ["--json"])
    out, err = capsys.readouterr()
    return code, (json.loads(out) if code == 0 else None), err


def test_compensate_gives_the_contract_table(capsys, tmp_path: Path, thesis_manifest: Path) -> None:
    report = tmp_path / "report.json"
    report.write_text(json.dumps(REPORT))
    code, out, err = _run(capsys, "compensate", "--manifest", str(thesis_manifest), "--report", str(report), "--speeds", "2,3,4")
    assert code == 0, err
    assert out["compensation"] == {"fork_encoder_scale": 0.82, "speed_sensor": {"slope": 1.062, "offset": -0.12}}
    n = len(out["speeds"])
    assert len(out["F_total"]) == n and all(len(r) == 4 for r in out["F_total"]) and len(out["G"]) == n
    p = out["predicted"]
    assert p["speeds"] == [2.0, 3.0, 4.0]
    assert all(len(p[k]) == 3 for k in ("reference_sil", "plain", "compensated"))
    assert max(p["error_compensated"]) < 0.01 < max(p["error_plain"])
    assert out["safety"]["passed"], out["safety"]
    assert out["source"]["diagnosis"] == str(report)


@pytest.mark.parametrize("content, needle", [("{not json", "not a JSON"), ('{"verdict": "explained"}', "no 'ranking'")])
def test_compensate_names_a_bad_report(capsys, tmp_path: Path, thesis_manifest: Path, content: str, needle: str) -> None:
    report = tmp_path / "bad.json"
    report.write_text(content)
    code, _, err = _run(capsys, "compensate", "--manifest", str(thesis_manifest), "--report", str(report))
    assert code == 2 and str(report) in err and needle in err


def test_validate_predicts_other_recordings(capsys, tmp_path: Path, thesis_manifest: Path) -> None:
    doc = json.loads(thesis_manifest.read_text())
    base = thesis_manifest.parent
    sines = [t for t in doc["trials"] if t["kind"] == "sine" and t["controller"] == "mm"][:3]
    sub = {**doc, "plant": str(base / doc["plant"]), "windows": str(base / doc["windows"]),
           "trials": [{**t, "file": str(base / t["file"])} for t in sines]}
    manifest = tmp_path / "sines.json"
    manifest.write_text(json.dumps(sub))
    report = tmp_path / "report.json"
    report.write_text(json.dumps(THESIS_LIKE))
    code, out, err = _run(capsys, "validate", "--manifest", str(manifest), "--report", str(report))
    assert code == 0, err
    assert set(out["fit"]) == {"nominal", "best"}
    assert out["fit"]["best"]["bode_mm_db"] < out["fit"]["nominal"]["bode_mm_db"]
    assert out["observations"]["bode"] >= 3
