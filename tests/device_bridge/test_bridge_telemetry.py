"""The Teensy log format: header, 5-decimal rows, atomic files; checked against a real recording."""

from __future__ import annotations

from pathlib import Path

import pytest

from device_bridge.errors import ProtocolError
from device_bridge.telemetry import TEENSY_HEADER, TeensyLogWriter, format_teensy_row, parse_teensy_row

RECORDINGS = Path(__file__).resolve().parents[3] / "shared" / "data" / "sbw-thesis-2024"


def test_rows_of_a_real_recording_are_reproduced_byte_for_byte() -> None:
    logs = sorted(RECORDINGS.glob("impulse/*.log"))
    if not logs:
        pytest.skip(f"thesis recordings not found under {RECORDINGS}")
    text = logs[0].read_text(encoding="ascii")
    lines = text.split("\n")
    assert lines[0] == TEENSY_HEADER
    rows = [parse_teensy_row(line) for line in lines[1:] if line]
    assert all(row is not None for row in rows) and len(rows) > 100
    rebuilt = TEENSY_HEADER + "\n" + "".join(format_teensy_row(row) + "\n" for row in rows)
    assert rebuilt == text


def test_writer_is_atomic_and_writes_the_header(tmp_path: Path) -> None:
    path = tmp_path / "trial.log"
    writer = TeensyLogWriter(path)
    writer.write_row([0.1234567, -3.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1e-7])
    assert not path.exists() and (tmp_path / "trial.log.part").exists()
    assert writer.close() == path
    assert path.read_text() == TEENSY_HEADER + "\n0.12346,-3.00000," + "0.00000," * 10 + "0.00000\n"
    assert not (tmp_path / "trial.log.part").exists()


def test_parse_rejects_header_and_garbled_lines() -> None:
    assert parse_teensy_row(TEENSY_HEADER) is None
    assert parse_teensy_row("1,2,3") is None
    assert parse_teensy_row(",".join(["x"] * 13)) is None
    assert parse_teensy_row(",".join(["1.5"] * 13)) == (1.5,) * 13
    with pytest.raises(ProtocolError):
        format_teensy_row([1.0] * 12)


def test_trial_file_names_follow_the_thesis_convention() -> None:
    from device_bridge.telemetry import trial_file_name

    assert trial_file_name("impulse", True, 3.0) == "eigen_mm_sil6.5n2_10.8kph.log"
    assert trial_file_name("impulse", False, 2.5) == "eigen_normal_sil6.5n2_9kph.log"
    assert trial_file_name("sine", True, 4.0, 1.0) == "bode_mm_4mps_1.0Hz.log"
    assert trial_file_name("sine", False, 4.0, 2.05) == "bode_normal_4mps_2.05Hz.log"
    if RECORDINGS.exists():
        names = {p.name for p in RECORDINGS.glob("*/*.log")}
        assert {trial_file_name("impulse", on, v) for on in (True, False) for v in (1.5, 2, 2.5, 3, 3.5, 4, 4.5, 5)} <= names
    with pytest.raises(ValueError):
        trial_file_name("sine", True, 4.0)
