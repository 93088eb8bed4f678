"""The simulated bike with concealed effects runs the diagnosis's own simulator, loop for loop."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from device_bridge.messages import ControllerMode
from device_bridge.simbike import SimulatedBicycle
from device_bridge.simbike.__main__ import parse_effects

EFFECTS = "motor_torque_gain=0.85,control_delay=0.012,steer_coulomb_friction=0.1,fork_encoder_scale=0.9," \
          "speed_sensor_calibration.slope=1.05,speed_sensor_calibration.offset=-0.1,steer_viscous_friction=0.2,parameter_error.IBxx=2.0"


def test_effects_parse_into_the_effect_library() -> None:
    effects = parse_effects(EFFECTS)
    names = sorted(e.name for e in effects)
    assert names == sorted(["motor_torque_gain", "control_delay", "steer_coulomb_friction", "fork_encoder_scale",
                            "speed_sensor_calibration", "steer_viscous_friction", "parameter_error"])
    speed = next(e for e in effects if e.name == "speed_sensor_calibration")
    assert speed.parameters == {"slope": 1.05, "offset": -0.1}


@pytest.mark.parametrize("text, needle", [("gremlin=1", "gremlin"), ("motor_torque_gain=abc", "not a number"),
                                          ("speed_sensor_calibration=1.1", "several parameters"),
                                          ("motor_torque_gain=99", "motor_torque_gain")])
def test_bad_effects_are_named(text: str, needle: str) -> None:
    with pytest.raises(ValueError, match=needle):
        parse_effects(text)


def test_bike_with_effects_is_the_diagnosis_simulator() -> None:
    from refbike.diagnosis.perturbation import perturbation
    from refbike.diagnosis.simulate import QUIET, simulate
    from refbike.dynamics.controllers import THESIS_SIL, SilOnly

    effects = parse_effects(EFFECTS)
    bike = SimulatedBicycle(speed=3.0, effects=effects)
    bike.impulse(40.0, 0.095)  # loops 0-9, as the simulator's pulse over [0, 0.1)
    rows = np.array([bike.step(ControllerMode.SIL, None) for _ in range(300)])
    rec = simulate(bike.params, SilOnly(THESIS_SIL), 3.0, 3.0, perturbation=perturbation(effects),
                   lean_torque=lambda t: np.where(t < 0.1, 40.0, 0.0), noise=QUIET, fork_rate_source="backward_difference")
    assert np.abs(rows[:, 3]).max() > 0.1
    np.testing.assert_allclose(rows[:, 3], rec["lean_rate"], atol=2e-5)  # the simulator logs 5 decimals
    np.testing.assert_allclose(rows[:, 5], rec["fork_angle"], atol=2e-5)
    np.testing.assert_allclose(rows[:, 1], 1.05 * 3.0 - 0.1)  # the logged speed is the sensor's


def test_command_line_refuses_bad_effects() -> None:
    run = subprocess.run([sys.executable, "-m", "device_bridge.simbike", "--pty", "--effects", "gremlin=1"],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and "gremlin" in run.stderr
