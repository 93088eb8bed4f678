"""Synthetic experiments with a concealed effect."""

from __future__ import annotations

import json

import numpy as np

from refbike.diagnosis.effects import EFFECT_TYPES, ForkEncoderScale, ParameterErrorEffect
from refbike.diagnosis.synthetic import BLIND_EFFECTS, generate_experiment, random_effect
from refbike.trials.analysis import analyse_experiment
from refbike.trials.manifest import load_experiment


def test_random_effect_draws_within_prior(thesis_plant) -> None:
    rng = np.random.default_rng(1)
    seen = set()
    for _ in range(40):
        e = random_effect(rng, thesis_plant)
        seen.add(e.name)
        if isinstance(e, ParameterErrorEffect):
            lo, hi = e.prior_for(thesis_plant)[e.parameter]
            assert lo <= e.value <= hi
        else:
            for k, v in e.parameters.items():
                lo, hi = EFFECT_TYPES[e.name].PRIOR[k]
                assert lo <= v <= hi
    assert seen <= set(BLIND_EFFECTS) and len(seen) >= 5


def test_generated_experiment_loads_and_analyses(tmp_path, thesis_plant) -> None:
    exp = generate_experiment(tmp_path, thesis_plant, [ForkEncoderScale(0.8)], impulse_speeds=(2.0, 4.0),
                              sine_frequencies=(1.0, 2.0), seed=5)
    text = exp.manifest.read_text()
    assert "fork_encoder_scale" not in text and "0.8" not in json.dumps(json.loads(text)["trials"])
    loaded = load_experiment(exp.manifest)
    assert len(loaded.trials) == 8 and loaded.matching is not None
    assert loaded.plant.values == thesis_plant.values
    result = analyse_experiment(loaded, windows="auto")
    impulse = [t for t in result.trials if t.kind == "impulse"]
    sine = [t for t in result.trials if t.kind == "sine"]
    assert impulse and all(len(t.weave) >= 2 for t in impulse)
    assert sine and all(len(t.bode) >= 1 for t in sine)
    assert exp.truth == (ForkEncoderScale(0.8),)
