"""The refbike command line of the contract: one JSON document on stdout, errors on stderr."""

import json
import subprocess
import sys

import pytest

from refbike.cli import main

DEP = "IRyy,IBxx,IBxz,IFyy,zB"


def run_json(capsys, *argv):
    code = main(list(argv) + ["--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


def test_eig(capsys, thesis_data_plant):
    doc = run_json(capsys, "eig", str(thesis_data_plant), "--speeds", "0:10:11")
    assert len(doc["speeds"]) == 11 and len(doc["eigenvalues"][0]) == 4
    assert set(doc["modes"]) == {"weave", "capsize", "castor"}
    assert doc["modes"]["weave"][0] is None and doc["modes"]["weave"][5][1] > 0
    assert 3 < doc["weave_speed"] < 5 and 5 < doc["capsize_speed"] < 7


def test_eig_bands(capsys, thesis_data_plant):
    doc = run_json(capsys, "eig", str(thesis_data_plant), "--speeds", "2:6:3", "--bands")
    lo, hi = doc["bands"]["weave"]["real"][1]
    assert lo <= doc["modes"]["weave"][1][0] <= hi


def test_design_at_5(capsys, thesis_data_plant):
    doc = run_json(capsys, "design", str(thesis_data_plant), "--change", "c=0.0763", "--dependent", DEP, "--solve-at", "5")
    assert doc["dependent"]["IRyy"] == pytest.approx(0.2618, abs=5e-5)
    assert doc["reference"]["c"] == 0.0763 and doc["feasible"] is False
    assert any("front_wheel" in v for v in doc["violations"])
    assert doc["residual"] > 0.1


def test_design_each_speed(capsys, thesis_data_plant):
    doc = run_json(capsys, "design", str(thesis_data_plant), "--change", "c=0.0763", "--dependent", DEP, "--solve-at", "each_speed", "--speeds", "1:8:8")
    assert len(doc["reference"]) == 8 and doc["residual"] < 1e-9
    assert doc["reference"][0]["parameters"]["IRyy"] == pytest.approx(0.12596, abs=1e-5)


def test_design_all_speeds_error_names_K0_12(capsys, thesis_data_plant):
    code = main(["design", str(thesis_data_plant), "--change", "c=0.0763", "--dependent", DEP, "--solve-at", "all_speeds", "--json"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert "K0_12" in err


def test_gains(capsys, thesis_manifest):
    doc = run_json(capsys, "gains", "--manifest", str(thesis_manifest), "--speeds", "1,2,5")
    assert len(doc["F"]) == 3 and len(doc["F"][0]) == 4 and len(doc["G"][0]) == 2
    # below v_avg F_total adds g2 * k_low (v_avg - v) to the lean-rate gain
    g2 = doc["G"][0][1]
    assert doc["F_total"][0][2] - doc["F"][0][2] == pytest.approx(g2 * 2.0 * 5.5)


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["eig", "missing.json", "--speeds", "0:1:2"], "missing.json"),
        (["eig", "PLANT", "--speeds", "0:1"], "--speeds"),
        (["design", "PLANT", "--change", "c", "--dependent", DEP, "--solve-at", "5"], "--change"),
        (["design", "PLANT", "--change", "trail=1", "--dependent", DEP, "--solve-at", "5"], "trail"),
        (["gains", "--manifest", "MANIFEST", "--speeds", "1,-2"], "--speeds"),
    ],
)
def test_errors_name_the_argument(capsys, thesis_data_plant, thesis_manifest, argv, needle):
    argv = [str(thesis_data_plant) if a == "PLANT" else str(thesis_manifest) if a == "MANIFEST" else a for a in argv]
    assert main(argv) == 2
    assert needle in capsys.readouterr().err


def test_console_script_runs(thesis_data_plant):
    proc = subprocess.run([sys.executable, "-m", "refbike.cli", "eig", str(thesis_data_plant), "--speeds", "1:2:2", "--json"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["speeds"] == [1.0, 2.0]
