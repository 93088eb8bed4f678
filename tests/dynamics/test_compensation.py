"""The compensation block and the firmware law of contract section 5."""

from __future__ import annotations

import math

import numpy as np
import pytest

from refbike.dynamics.compensation import IDENTITY, CompensatedController, Compensation, CompensationError, firmware_command
from refbike.dynamics.gain_table import GainSchedule, TableController

SPEEDS = np.array([1.0, 2.0, 4.0])
F = np.array([[-0.35, 0.09, -0.28, 0.02], [-0.35, 0.44, -0.56, 0.03], [-0.3, 1.9, 4.0, 0.06]])
G = np.array([[-0.0018, 1.04], [-0.0018, 1.03], [-0.002, 1.02]])
BLOCK = {"fork_encoder_scale": 0.82, "lean_rate_gyro_scale": 1.1, "speed_sensor": {"slope": 1.062, "offset": -0.12},
         "motor_torque_gain": 0.9, "steer_viscous_friction": 0.3, "steer_coulomb_friction": {"tau": 0.2, "width": 0.05}}


def test_identity_law_is_the_plain_table() -> None:
    table = GainSchedule(SPEEDS, F, G)
    x = np.array([0.01, -0.02, 0.3, -0.4])
    for v in (0.5, 1.5, 3.3, 9.0):
        Fv, Gv = table.interpolate([v])
        assert firmware_command(SPEEDS, F, G, IDENTITY, x, v, 0.7) == pytest.approx(float(Fv[0] @ x + Gv[0, 1] * 0.7), abs=1e-12)


def test_law_follows_the_contract_formula() -> None:
    c = Compensation.from_dict(BLOCK)
    x_m = np.array([0.02, 0.05, -0.3, 0.8])
    v_m, hand = 3.0, 0.4
    v_c = (v_m + 0.12) / 1.062
    x_c = np.array([x_m[0], x_m[1] / 0.82, x_m[2] / 1.1, x_m[3] / 0.82])
    Fv = np.array([np.interp(v_c, SPEEDS, F[:, j]) for j in range(4)])
    g2 = np.interp(v_c, SPEEDS, G[:, 1])
    expected = (Fv @ x_c + g2 * hand + 0.3 * x_c[3] + 0.2 * math.tanh(x_c[3] / 0.05)) / 0.9
    assert firmware_command(SPEEDS, F, G, c, x_m, v_m, hand) == pytest.approx(expected, abs=1e-12)
    assert firmware_command(SPEEDS, F, G, c, -1000 * x_m, v_m, hand, motor_limit=5.0) == 5.0


def test_block_round_trip_leaves_identity_entries_out() -> None:
    c = Compensation.from_dict(BLOCK)
    assert Compensation.from_dict(c.to_dict()) == c
    assert c.to_dict() == BLOCK
    assert IDENTITY.to_dict() == {} and Compensation.from_dict({}) is IDENTITY and Compensation.from_dict(None) is IDENTITY


@pytest.mark.parametrize("block, needle", [
    ({"fork_encoder_scale": 0.0}, "fork_encoder_scale"),
    ({"motor_gain": 0.9}, "unknown"),
    ({"speed_sensor": {"slope": 1.0, "bias": 0.1}}, "speed_sensor: unknown"),
    ({"steer_coulomb_friction": {"tau": 0.2}}, "width"),
    ({"steer_viscous_friction": float("nan")}, "steer_viscous_friction"),
    ({"motor_torque_gain": True}, "motor_torque_gain"),
])
def test_bad_blocks_are_refused_by_name(block, needle) -> None:
    with pytest.raises(CompensationError, match=needle):
        Compensation.from_dict(block)


def test_linearised_controller_is_the_law_at_small_rates() -> None:
    c = Compensation.from_dict(BLOCK)
    ctl = CompensatedController(TableController(GainSchedule(SPEEDS, F, G)), c)
    x_m = np.array([1e-4, -2e-4, 3e-4, 1e-5])  # deltadot_c << width: tanh is linear
    for v_m in (1.7, 3.0):
        Fm, Gm = ctl.gains([v_m])
        law = firmware_command(SPEEDS, F, G, c, x_m, v_m, 0.0)
        assert float(Fm[0] @ x_m) == pytest.approx(law, rel=1e-6)
        assert float(Gm[0, 1]) == pytest.approx(firmware_command(SPEEDS, F, G, c, np.zeros(4), v_m, 1.0), rel=1e-12)
