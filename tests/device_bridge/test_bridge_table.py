"""DeviceImage: validation, canonical image and hash, interpolation by measured speed."""

from __future__ import annotations

import numpy as np
import pytest

from device_bridge.errors import TableError
from device_bridge.table import MAX_ROWS, ROW_BYTES, DeviceImage, validate_image


def _table() -> DeviceImage:
    speeds = [1.0, 2.0, 4.0]
    F = [[1.0, 2.0, 3.0, 4.0], [3.0, 2.0, 1.0, 0.0], [-1.0, 0.0, 1.0, 2.0]]
    G = [[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]]
    return DeviceImage(speeds, F, G)


def test_image_round_trip_and_layout() -> None:
    table = _table()
    image = table.to_image()
    assert len(image) == 3 * ROW_BYTES
    assert np.frombuffer(image[:28], "<f4").tolist() == [1.0, 1.0, 2.0, 3.0, 4.0, 0.0, 1.0]
    assert DeviceImage.from_image(image) == table


def test_content_hash_is_stable_and_sensitive() -> None:
    table = _table()
    assert table.content_hash == _table().content_hash and len(table.content_hash) == 64
    F = np.array(table.F, dtype=float)
    F[1, 2] += 1e-3
    assert DeviceImage(table.speeds, F, table.G).content_hash != table.content_hash
    # values that round to the same float32 are the same table
    assert DeviceImage(np.array(table.speeds, float) + 1e-12, table.F, table.G) == table


@pytest.mark.parametrize(
    ("speeds", "F", "G", "match"),
    [
        ([1.0, 1.0], np.zeros((2, 4)), np.zeros((2, 2)), "increasing"),
        ([2.0, 1.0], np.zeros((2, 4)), np.zeros((2, 2)), "increasing"),
        ([1.0, 2.0], np.zeros((2, 3)), np.zeros((2, 2)), "shape"),
        ([1.0, np.nan], np.zeros((2, 4)), np.zeros((2, 2)), "non-finite"),
        ([1.0, 2.0], np.full((2, 4), 1e39), np.zeros((2, 2)), "float32"),
        ([], np.zeros((0, 4)), np.zeros((0, 2)), "rows"),
        (np.arange(MAX_ROWS + 1.0), np.zeros((MAX_ROWS + 1, 4)), np.zeros((MAX_ROWS + 1, 2)), "rows"),
    ],
)
def test_invalid_tables_are_refused(speeds, F, G, match: str) -> None:
    with pytest.raises(TableError, match=match):
        DeviceImage(speeds, F, G)


def test_validate_image_reports_the_reason() -> None:
    image = bytearray(_table().to_image())
    assert validate_image(bytes(image)) is None
    assert "whole number" in validate_image(bytes(image[:-1]))
    image[0:4] = np.float32(9.0).tobytes()  # first speed above the second
    assert "increasing" in validate_image(bytes(image))


def test_interpolation_is_linear_and_clamped() -> None:
    table = _table()
    F, G = table.gains_at(1.5)
    np.testing.assert_allclose(F, [2.0, 2.0, 2.0, 2.0])
    np.testing.assert_allclose(G, [0.25, 0.75])
    F, G = table.gains_at(3.0)
    np.testing.assert_allclose(F, [1.0, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(table.gains_at(-3.0)[0], [1.0, 2.0, 3.0, 4.0])
    np.testing.assert_allclose(table.gains_at(30.0)[1], [1.0, 0.0])


def test_fork_torque_uses_feedback_and_the_hand_torque_gain() -> None:
    table = _table()
    x = np.array([0.1, -0.2, 0.3, 0.4])
    # at 2 m/s: F = [3, 2, 1, 0], G[1] = 0.5
    assert table.fork_torque(2.0, x, 2.0) == pytest.approx(0.3 - 0.4 + 0.3 + 0.0 + 1.0)


def test_compensated_image_round_trips_and_keeps_its_block() -> None:
    from device_bridge.table import COMPENSATION_BYTES, ROW_BYTES, image_schema

    doc = {"speeds": [1.0, 1.5, 2.0], "F_total": [[-0.35, 0.09, -0.28, 0.02]] * 3, "G": [[-0.0018, 1.0376]] * 3,
           "compensation": {"fork_encoder_scale": 0.82, "speed_sensor": {"slope": 1.062, "offset": -0.12},
                            "motor_torque_gain": 0.9, "steer_viscous_friction": 0.3,
                            "steer_coulomb_friction": {"tau": 0.2, "width": 0.05}},
           "source": {"design": "thesis reference"}}
    table = DeviceImage.from_contract(doc)
    image = table.to_image()
    assert len(image) == 3 * ROW_BYTES + COMPENSATION_BYTES and image_schema(3, len(image)) == 2
    back = DeviceImage.from_image(image)
    assert back == table and back.schema_id == 2
    np.testing.assert_array_equal(back.compensation, table.compensation)
    plain = DeviceImage.from_contract({k: doc[k] for k in ("speeds", "F_total", "G")})
    assert plain.schema_id == 1 and plain.content_hash != table.content_hash
    # the law divides by the motor factor and the sensor scales
    x = np.array([0.0, 0.082, 0.0, 0.0])  # measured fork angle 0.082 rad = 0.1 rad true
    assert table.fork_torque(1.0 * 1.062 - 0.12, x, 0.0) == pytest.approx(0.09 * 0.1 / 0.9, rel=1e-6)


@pytest.mark.parametrize("block, needle", [({"motor_torque_gain": 0.0}, "motor_torque_gain"), ({"gremlin": 1}, "gremlin"),
                                           ({"steer_coulomb_friction": {"tau": 0.2}}, "steer_coulomb_friction")])
def test_bad_compensation_blocks_are_refused(block, needle) -> None:
    doc = {"speeds": [1.0, 2.0], "F_total": [[0.0] * 4] * 2, "G": [[0.0, 1.0]] * 2, "compensation": block}
    with pytest.raises(TableError, match=needle):
        DeviceImage.from_contract(doc)
