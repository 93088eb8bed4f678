"""Diagnosis beyond the blind suite: two concealed effects, twice the noise, another bicycle.

Run: ``.venv/bin/python bench/bench_robustness.py`` (about 20 s per case). Prints one line per
case: the concealed effects, the verdict and the top-ranked model's effects. Not timed.
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path
from typing import Any

from refbike.diagnosis.effects import make_effect
from refbike.diagnosis.report import diagnose
from refbike.diagnosis.simulate import NoiseModel
from refbike.diagnosis.synthetic import generate_experiment
from refbike.dynamics.parameters import ParameterSet, load_parameter_set
from refbike.trials.manifest import load_experiment

PLANT = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "sbw-thesis-2024" / "plant.json"
#: Meijaard et al. (2007) benchmark bicycle
BENCHMARK = dict(w=1.02, c=0.08, lam=math.pi / 10, g=9.81, rR=0.3, mR=2.0, IRxx=0.0603, IRyy=0.12, xB=0.3, zB=-0.9,
                 mB=85.0, IBxx=9.2, IBxz=2.4, IByy=11.0, IBzz=2.8, xH=0.9, zH=-0.7, mH=4.0, IHxx=0.05892,
                 IHxz=-0.00756, IHyy=0.06, IHzz=0.00708, rF=0.35, mF=3.0, IFxx=0.1405, IFyy=0.28)
DOUBLE_NOISE = NoiseModel(0.002, 0.028, 0.001, 0.02, 0.03, 0.8, 1.0)
#: the thesis SIL gains hold the benchmark bicycle only from about 4 m/s, and only with matching off
OTHER_BIKE: dict[str, Any] = {"impulse_speeds": (4.0, 4.5, 5.0, 5.5, 6.0), "sine_speed": 5.0, "matching": None}
TYRE = "tire_lateral_slip"

CASES: list[tuple[str, list[tuple[str, dict[str, float]]], dict[str, Any]]] = [
    ("thesis bike", [("control_delay", {"tau": 0.012}), ("steer_viscous_friction", {"c": 0.3})], {}),
    ("thesis bike", [("fork_encoder_scale", {"s": 0.85}), ("steer_coulomb_friction", {"tau": 0.2})], {}),
    ("thesis bike", [(TYRE, {"relaxation_length": 0.1, "cornering_stiffness": 14.0}), ("motor_torque_gain", {"k": 0.85})], {}),
    ("thesis bike, noise x2", [("steer_viscous_friction", {"c": 0.3})], {"noise": DOUBLE_NOISE}),
    ("thesis bike, noise x2", [(TYRE, {"relaxation_length": 0.1, "cornering_stiffness": 14.0})], {"noise": DOUBLE_NOISE}),
    ("thesis bike, noise x2", [], {"noise": DOUBLE_NOISE}),
    ("benchmark bike", [], OTHER_BIKE),
    ("benchmark bike", [("control_delay", {"tau": 0.018})], OTHER_BIKE),
    ("benchmark bike", [("steer_viscous_friction", {"c": 0.44})], OTHER_BIKE),
    ("benchmark bike", [(TYRE, {"relaxation_length": 0.25, "cornering_stiffness": 12.0})], OTHER_BIKE),
    ("benchmark bike", [(TYRE, {"relaxation_length": 0.3, "cornering_stiffness": 17.0})], OTHER_BIKE),
]


def main() -> None:
    thesis = load_parameter_set(PLANT)
    benchmark = ParameterSet(values=BENCHMARK, name="Meijaard 2007 benchmark")
    for i, (label, spec, options) in enumerate(CASES):
        t0 = time.perf_counter()
        bike = benchmark if label.startswith("benchmark") else thesis
        effects = [make_effect(name, params) for name, params in spec]
        with tempfile.TemporaryDirectory() as tmp:
            gen = generate_experiment(tmp, bike, effects, seed=31 + i, **options)
            report = diagnose(load_experiment(gen.manifest))
        top = report["ranking"][0]["effects"] if report["ranking"] else []
        found = " + ".join(f"{e['effect']}{ {k: round(v, 4) for k, v in e['parameters'].items()} }" for e in top)
        truth = " + ".join(f"{n}{p}" for n, p in spec) or "none"
        print(f"{label:22s} {truth} -> {report['verdict']}: {found} ({time.perf_counter() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
