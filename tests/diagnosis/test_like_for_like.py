"""Like for like, end to end: on noise-free synthetic recordings, the predictions of the true model
(through the same estimators, windows and logged states) equal what the recordings give.

Any gap here is a bias the fits would absorb into a wrong effect or a wrong size.
"""

from __future__ import annotations

import numpy as np
import pytest

from refbike.diagnosis.effects import SteerViscousFriction, TireLateralSlip
from refbike.diagnosis.observations import collect_observations, wrap_deg
from refbike.diagnosis.perturbation import perturbation
from refbike.diagnosis.predict import Model, estimator_bias, predict
from refbike.diagnosis.report import setting_from_experiment
from refbike.diagnosis.simulate import QUIET
from refbike.diagnosis.synthetic import generate_experiment
from refbike.trials.manifest import load_experiment


@pytest.mark.slow
@pytest.mark.parametrize("effect", [TireLateralSlip(0.12, 12.0), SteerViscousFriction(0.44),
                                    # stiff tyres: the loop's fast mode rings under the push (2 m/s^2, barely
                                    # above the push threshold); windows started 3 rows early, 0.3 rad/s off
                                    TireLateralSlip(0.1035, 18.2)],
                         ids=["tyre_slip", "viscous", "stiff_tyre"])
def test_true_model_predicts_noise_free_recordings(tmp_path, thesis_plant, effect) -> None:
    gen = generate_experiment(tmp_path, thesis_plant, [effect], seed=5, noise=QUIET)
    experiment = load_experiment(gen.manifest)
    obs = collect_observations(experiment)
    setting = setting_from_experiment(experiment)
    model = Model(perturbation([effect]))
    pred = predict(setting, model, obs, estimator_bias(setting, model, obs))
    assert len(obs.weave) >= 20 and len(obs.bode) >= 8
    sigma = np.abs([o.sigma for o in obs.weave] - pred.sigma)
    omega = np.abs([o.omega for o in obs.weave] - pred.omega)
    bode = np.abs(np.concatenate([[o.lean_rate_db for o in obs.bode] - pred.lean_rate_db,
                                  [o.fork_angle_db for o in obs.bode] - pred.fork_angle_db]))
    assert np.median(sigma) < 0.01 and np.median(omega) < 0.01, (sigma, omega)
    assert sigma.max() < 0.05 and omega.max() < 0.05, (sigma, omega)
    assert bode.max() < 0.05, bode
    phase = np.abs(wrap_deg(np.concatenate([[o.lean_rate_deg for o in obs.bode] - pred.lean_rate_deg,
                                            [o.fork_angle_deg for o in obs.bode] - pred.fork_angle_deg])))
    assert phase.max() < 0.3, phase
