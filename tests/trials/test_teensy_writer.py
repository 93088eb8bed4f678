"""The Teensy log format: header, 5-decimal rows, atomic files; checked against a real recording."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from refbike.trials.filenames import metadata_from_filename, trial_file_name
from refbike.trials.recording import TEENSY_COLUMNS, Recording, TrialMetadata
from refbike.trials.teensy_log import parse_teensy_row, read_teensy_log
from refbike.trials.teensy_writer import TEENSY_HEADER, TeensyLogWriter, format_teensy_log, format_teensy_row, write_teensy_log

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
    assert format_teensy_log(read_teensy_log(logs[0])) == text  # the bulk writer prints the same


def test_writer_is_atomic_and_writes_the_header(tmp_path: Path) -> None:
    path = tmp_path / "trial.log"
    writer = TeensyLogWriter(path)
    writer.write_row([0.1234567, -3.0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1e-7])
    assert not path.exists() and (tmp_path / "trial.log.part").exists()
    assert writer.close() == path
    assert path.read_text() == TEENSY_HEADER + "\n0.12346,-3.00000," + "0.00000," * 10 + "0.00000\n"
    assert not (tmp_path / "trial.log.part").exists()


def test_an_aborted_writer_leaves_no_file(tmp_path: Path) -> None:
    writer = TeensyLogWriter(tmp_path / "trial.log")
    writer.write_rows(np.zeros((3, 13)))
    writer.abort()
    assert list(tmp_path.iterdir()) == []


def test_a_written_recording_reads_back_exactly(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    cols = {c: np.round(rng.uniform(-1, 1, 50), 5) + 0.0 for c in TEENSY_COLUMNS}
    rec = Recording.from_arrays(100.0, TrialMetadata(), "x.log", **cols)
    back = read_teensy_log(write_teensy_log(rec, tmp_path / "sub" / "x.log"))
    for c in TEENSY_COLUMNS:
        np.testing.assert_array_equal(back[c], rec[c])


def test_parse_rejects_header_and_garbled_lines() -> None:
    assert parse_teensy_row(TEENSY_HEADER) is None
    assert parse_teensy_row("1,2,3") is None
    assert parse_teensy_row(",".join(["x"] * 13)) is None
    assert parse_teensy_row(",".join(["nan"] * 13)) is None
    assert parse_teensy_row(",".join(["1.5"] * 13)) == (1.5,) * 13
    assert parse_teensy_row("," + ",".join(["1.5"] * 12)) == (0.0,) + (1.5,) * 12  # as the file reader
    with pytest.raises(ValueError, match="13 values"):
        format_teensy_row([1.0] * 12)


def test_trial_file_names_follow_the_thesis_convention() -> None:
    assert trial_file_name("impulse", "mm", 3.0) == "eigen_mm_sil6.5n2_10.8kph.log"
    assert trial_file_name("impulse", "sil", 2.5) == "eigen_normal_sil6.5n2_9kph.log"
    assert trial_file_name("sine", "mm", 4.0, 1.0) == "bode_mm_4mps_1.0Hz.log"
    assert trial_file_name("sine", "sil", 4.0, 2.05) == "bode_normal_4mps_2.05Hz.log"
    if RECORDINGS.exists():
        names = {p.name for p in RECORDINGS.glob("*/*.log")}
        assert {trial_file_name("impulse", c, v) for c in ("sil", "mm") for v in (1.5, 2, 2.5, 3, 3.5, 4, 4.5, 5)} <= names
        for name in names:  # every thesis name is read and made again by the same rules
            m = metadata_from_filename(name)
            assert trial_file_name(m.kind, m.controller, m.speed_mps, m.frequency_hz) == name
    with pytest.raises(ValueError):
        trial_file_name("sine", "mm", 4.0)
    with pytest.raises(ValueError, match="controller"):
        trial_file_name("impulse", "on", 4.0)
