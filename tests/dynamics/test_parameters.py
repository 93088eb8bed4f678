"""Parameter sets: formats, validation naming the field, uncertainties, immutability."""

import json
import math

import pytest

from refbike.dynamics.errors import ParameterError
from refbike.dynamics.parameters import (
    ParameterSet,
    load_parameter_set,
    parameter_set_from_benchmark_txt,
    parameter_set_from_dict,
    save_parameter_set,
)


def test_thesis_plant_uncertainty_forms(thesis_plant):
    assert thesis_plant.uncertainty["w"] == (0.01, 0.01)
    assert thesis_plant.uncertainty["IBxx"] == (0.64, 1.36)
    assert thesis_plant.uncertainty["IRyy"] == pytest.approx((0.2 * 0.1641, 0.2 * 0.1641))
    assert thesis_plant.bounds("IBxx") == pytest.approx((1.0, 3.0))
    assert "IByy" not in thesis_plant


@pytest.mark.parametrize("suffix", [".json", ".txt"])
def test_round_trip(tmp_path, benchmark, suffix):
    params = ParameterSet(values=benchmark.values, uncertainty={"IBxx": 0.1}, name="bench")
    path = tmp_path / f"BenchBenchmark{suffix}"
    save_parameter_set(params, path)
    back = load_parameter_set(path)
    assert dict(back.values) == dict(params.values)
    assert back.uncertainty["IBxx"] == (0.1, 0.1)


def test_bicycleparameters_text(benchmark):
    text = "\n".join(f"{k} = {v}" for k, v in benchmark.values.items()) + "\nIBxx = 9.2+/-0.05\n"
    with pytest.raises(ParameterError, match="line 27: IBxx.*twice"):
        parameter_set_from_benchmark_txt(text)
    lines = [f"{k} = {v}+/-0.01" if k == "c" else f"{k} = {v}" for k, v in benchmark.values.items()]
    params = parameter_set_from_benchmark_txt("# comment\n" + "\n".join(lines))
    assert params.uncertainty == {"c": (0.01, 0.01)}


@pytest.mark.parametrize(
    "change, field",
    [
        ({"lam": 18.0}, "lam"),  # degrees for radians
        ({"w": -1.0}, "w"),
        ({"mB": "heavy"}, "mB"),
        ({"IBxx": math.nan}, "IBxx"),
        ({"zB": -900.0}, "zB"),  # millimetres for metres
        ({"trail": 0.08}, "trail"),
    ],
)
def test_bad_values_name_the_field(benchmark, change, field):
    doc = {"parameters": {**benchmark.values, **change}}
    with pytest.raises(ParameterError) as err:
        parameter_set_from_dict(doc)
    assert field in err.value.field


def test_missing_and_bad_uncertainty(benchmark):
    values = dict(benchmark.values)
    del values["IFyy"]
    with pytest.raises(ParameterError, match="IFyy.*missing"):
        parameter_set_from_dict({"parameters": values})
    with pytest.raises(ParameterError, match="uncertainty.c"):
        parameter_set_from_dict({"parameters": dict(benchmark.values), "uncertainty": {"c": "ten percent"}})
    with pytest.raises(ParameterError, match="uncertainty.c"):
        parameter_set_from_dict({"parameters": dict(benchmark.values), "uncertainty": {"c": [0.1, -0.1]}})


def test_bad_json_names_line(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{"parameters": {"w": 1.0,}}')
    with pytest.raises(ParameterError, match="bad.json: line 1 column"):
        load_parameter_set(path)


def test_sets_are_immutable(benchmark):
    changed = benchmark.with_values({"c": 0.07})
    assert benchmark["c"] == 0.08 and changed["c"] == 0.07
    with pytest.raises(TypeError):
        benchmark.values["c"] = 1.0  # type: ignore[index]


def test_failed_save_leaves_old_file(tmp_path, benchmark, monkeypatch):
    path = tmp_path / "p.json"
    save_parameter_set(benchmark, path)
    before = path.read_text()
    monkeypatch.setattr(json, "dumps", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("disk full")))
    with pytest.raises(RuntimeError):
        save_parameter_set(benchmark.with_values({"c": 0.05}), path)
    assert path.read_text() == before
    assert [p.name for p in tmp_path.iterdir()] == ["p.json"]
