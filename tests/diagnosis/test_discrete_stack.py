"""The stacked sampled loops equal the one-at-a-time ones."""

from __future__ import annotations

import numpy as np
import pytest

from refbike.diagnosis.discrete import discrete_bode, discrete_weave, sampled_loop
from refbike.diagnosis.discrete_stack import sampled_loops, stacked_bode, stacked_weaves
from refbike.diagnosis.effects import (
    ControlDelay,
    ForkEncoderScale,
    MotorTorqueGain,
    ParameterErrorEffect,
    SpeedSensorCalibration,
    SteerViscousFriction,
    TireLateralSlip,
)
from refbike.diagnosis.perturbation import perturbation

SPEEDS = [1.5, 2.5, 4.0, 4.0, 5.0]
EXTRA = [0.0, 0.1, 0.0, 0.3, 0.05]
CASES = {
    "none": [],
    "sensors and motor": [ForkEncoderScale(0.8), MotorTorqueGain(0.9, scope="except_sil"), SpeedSensorCalibration(1.06, -0.12)],
    "delay and friction": [ControlDelay(0.0137), SteerViscousFriction(0.3)],
    "whole-sample delay": [ControlDelay(0.02)],
    "plant and tyres": [ParameterErrorEffect("IBxx", 2.2), TireLateralSlip(0.1, 14.0)],
}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("fork_rate", ["exact", "backward_difference"])
def test_stack_equals_single_loops(thesis_plant, matching, sil_only, case: str, fork_rate: str) -> None:
    p = perturbation(CASES[case])
    scope = next((e.scope for e in CASES[case] if isinstance(e, MotorTorqueGain)), "all")
    for ctl in (sil_only, matching):
        stack = sampled_loops(thesis_plant, ctl, SPEEDS, p, extra_viscous=EXTRA, motor_scope=scope, fork_rate=fork_rate)
        singles = [sampled_loop(thesis_plant, ctl, v, p, extra_viscous=e, motor_scope=scope, fork_rate=fork_rate)
                   for v, e in zip(SPEEDS, EXTRA)]
        for i, one in enumerate(singles):
            np.testing.assert_allclose(stack.M[i], one.M, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(stack.N[i], one.N, rtol=1e-12, atol=1e-14)
            np.testing.assert_allclose(stack.C, one.C)
        near = [complex(-2, 8)] * len(SPEEDS)
        np.testing.assert_allclose(stacked_weaves(stack, range(len(SPEEDS)), near),
                                   [discrete_weave(one, near[0]) for one in singles], rtol=1e-9)
        which, freqs = [0, 2, 2, 4], [1.0, 1.5, 3.0, 2.0]
        gain, phase = stacked_bode(stack, which, freqs)
        for j, (i, f) in enumerate(zip(which, freqs)):
            g1, ph1 = discrete_bode(singles[i], [f])
            np.testing.assert_allclose(gain[:, j], g1[:, 0], atol=1e-9)
            np.testing.assert_allclose(phase[:, j], ph1[:, 0], atol=1e-7)


def test_one_matrix_exponential_for_single_matrices_and_stacks() -> None:
    from scipy.linalg import expm

    from refbike.diagnosis.discrete import _expm

    rng = np.random.default_rng(3)
    stack = rng.normal(scale=0.8, size=(4, 5, 5))
    stack[2] *= 6.0  # one matrix needs squaring steps the others do not
    together = _expm(stack)
    for M, E in zip(stack, together, strict=True):
        assert np.allclose(_expm(M), expm(M), rtol=1e-12, atol=1e-12)
        assert np.allclose(E, expm(M), rtol=1e-12, atol=1e-12)
