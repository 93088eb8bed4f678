"""Readers: Teensy logs (13 and 11 columns), RefBike CSV, file names, bad files refused precisely."""

from __future__ import annotations

import numpy as np
import pytest

from refbike.trials.errors import RecordingError
from refbike.trials.filenames import metadata_from_filename
from refbike.trials.own_csv import format_trial_csv, read_trial_csv, write_trial_csv
from refbike.trials.reader import convert_to_trial_csv, read_recording
from refbike.trials.recording import TEENSY_COLUMNS, TEENSY_COLUMNS_11, Recording, TrialMetadata
from refbike.trials.teensy_log import read_teensy_log

HEADER = ",".join(TEENSY_COLUMNS)


def _row(k: int, ncol: int = 13) -> str:
    return ",".join(f"{0.01 * (k % 10 + 1) * (j + 1):.5f}" for j in range(ncol))


def _log(n: int = 20, ncol: int = 13) -> str:
    header = HEADER if ncol == 13 else ",".join(TEENSY_COLUMNS_11)
    return header + "\n" + "\n".join(_row(k, ncol) for k in range(n)) + "\n"


def test_reads_values_exactly():
    rec = read_teensy_log(_log(20).encode())
    assert rec.n_rows == 20
    assert rec.names == TEENSY_COLUMNS
    assert rec["lean_rate"][3] == pytest.approx(0.01 * 4 * 4)
    np.testing.assert_allclose(rec.time()[:3], [0.0, 0.01, 0.02])
    with pytest.raises(ValueError):
        rec["lean_rate"][0] = 1.0  # read-only arrays keep the frozen dataclass honest


def test_eleven_column_variant_and_empty_first_field():
    lines = _log(5, ncol=11).splitlines()
    lines[2] = "," + lines[2].split(",", 1)[1]
    rec = read_teensy_log(("\n".join(lines) + "\n").encode())
    assert rec.names == TEENSY_COLUMNS_11
    assert rec["sil_command"][1] == 0.0
    assert rec["speed"][1] == pytest.approx(0.02 * 2)


def test_streaming_chunks_give_same_result():
    data = _log(500).encode()
    whole = read_teensy_log(data)
    chunked = read_teensy_log(data, chunk_bytes=97)  # chunk boundaries fall mid-line
    for name in whole.names:
        np.testing.assert_array_equal(whole[name], chunked[name])


def test_missing_final_newline_and_crlf():
    rec = read_teensy_log(_log(4).replace("\n", "\r\n").rstrip("\r\n").encode())
    assert rec.n_rows == 4


def _corrupt(line_index: int, new_line: str, n: int = 30) -> bytes:
    lines = _log(n).splitlines()
    lines[line_index] = new_line
    return ("\n".join(lines) + "\n").encode()


BAD_CASES = {
    "non-numeric": (_corrupt(7, _row(6).replace("0.21000", "abc", 1)), 8, "is not a number"),
    "nan": (_corrupt(9, "nan," + _row(8).split(",", 1)[1]), 10, "not a finite number"),
    "impossible": (_corrupt(4, ",".join(["0.1", "0.2", "7.50000"] + _row(3).split(",")[3:])), 5, "impossible"),
    "too many columns": (_corrupt(12, _row(11) + ",0.5"), 13, "columns"),
    "too few columns": (_corrupt(12, ",".join(_row(11).split(",")[:-1])), 13, "columns"),
    "empty cell": (_corrupt(3, _row(2).replace(",", ",,", 1).replace(",,", ",", 0)[:0] + "0.1,,0.3," + ",".join(_row(2).split(",")[3:])), 4, "empty"),
    "binary": (_corrupt(5, "0.1,\x00\x01\x02," + ",".join(_row(4).split(",")[2:])), 6, "binary"),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_cells_are_refused_naming_line_and_column(case):
    data, line, words = BAD_CASES[case]
    with pytest.raises(RecordingError) as info:
        read_teensy_log(data)
    err = info.value
    assert err.line == line, str(err)
    assert words in str(err)
    assert err.column is not None and f"line {line}, column {err.column}" in str(err)


def test_compensating_column_errors_are_found():
    lines = _log(10).splitlines()
    lines[3] = _row(2) + ",0.1"              # one extra
    lines[6] = ",".join(_row(5).split(",")[:-1])  # one missing: totals still match
    with pytest.raises(RecordingError) as info:
        read_teensy_log(("\n".join(lines) + "\n").encode())
    assert info.value.line == 4


def test_non_finite_column_is_named():
    data = _corrupt(9, ",".join(_row(8).split(",")[:3] + ["inf"] + _row(8).split(",")[4:]))
    with pytest.raises(RecordingError) as info:
        read_teensy_log(data)
    assert info.value.column_name == "lean_rate" and info.value.column == 4


def test_truncated_file_is_refused():
    data = _log(30).encode()
    cut = data[: data.rfind(b",", 0, len(data) - 40)]
    with pytest.raises(RecordingError, match="truncated"):
        read_teensy_log(cut)
    with pytest.raises(RecordingError, match="no data rows"):
        read_teensy_log((HEADER + "\n").encode())
    with pytest.raises(RecordingError, match="empty file"):
        read_teensy_log(b"")


@pytest.mark.parametrize("header, words", [
    (HEADER.replace("lean_rate", "lean_rat"), "unknown column 'lean_rat'"),
    (HEADER.replace(",fork_rate", ""), "missing column(s) fork_rate"),
    (HEADER.replace("fork_rate", "fork_angle"), "appears twice"),
    ("\x89PNG\x00\x1a", "header is not text"),
])
def test_wrong_or_missing_columns_are_refused(header, words):
    body = _log(3).split("\n", 1)[1]
    with pytest.raises(RecordingError) as info:
        read_teensy_log((header + "\n" + body).encode("latin-1"))
    assert words in str(info.value) and info.value.line == 1


def test_binary_file_is_refused():
    rng = np.random.default_rng(1)
    blob = (HEADER + "\n").encode() + rng.integers(0, 256, 5000, dtype=np.uint8).tobytes()
    with pytest.raises(RecordingError, match="binary"):
        read_teensy_log(blob)


def test_refused_file_leaves_nothing(tmp_path):
    bad = tmp_path / "eigen_mm_sil6.5n2_10.8kph.log"
    bad.write_bytes(_corrupt(25, _row(24).replace("0.", "x.", 1)))
    target = tmp_path / "out.csv"
    with pytest.raises(RecordingError):
        convert_to_trial_csv(bad, target)
    assert list(tmp_path.iterdir()) == [bad]


def test_own_csv_round_trip(tmp_path):
    src = read_teensy_log(_log(50).encode(), metadata=TrialMetadata(kind="sine", controller="mm", speed_mps=4.0,
                                                                   frequency_hz=1.5))
    path = tmp_path / "trial.csv"
    write_trial_csv(src, path)
    back = read_recording(path)
    assert back.metadata.kind == "sine" and back.metadata.frequency_hz == 1.5
    assert back.sample_rate_hz == pytest.approx(100.0)
    for name in src.names:
        np.testing.assert_allclose(back[name], src[name], rtol=1e-11, atol=0)
    np.testing.assert_allclose(back.time(), src.time(), atol=1e-12)


@pytest.mark.parametrize("edit, words, line", [
    (lambda t: t.replace("# kind = sine", "# colour = red"), "unknown metadata key", 3),
    (lambda t: t.replace("time_s,", "t,", 1), "first column must be time_s", None),
    (lambda t: t.replace("\n0.01,", "\n0,", 1), "time_s must increase", None),
    (lambda t: t.replace("# refbike-trial 1", "# refbike-trial 9"), "version", 1),
])
def test_own_csv_refusals(edit, words, line):
    rec = Recording.from_arrays(100.0, TrialMetadata(kind="sine"), lean_rate=np.arange(5.0), hand_torque=np.ones(5))
    text = edit(format_trial_csv(rec))
    with pytest.raises(RecordingError) as info:
        read_trial_csv(text.encode())
    assert words in str(info.value)
    if line is not None:
        assert info.value.line == line


def test_metadata_from_thesis_file_names():
    m = metadata_from_filename("impulse/eigen_normal_sil6.5n2_16.2kph.log")
    assert (m.kind, m.controller, m.speed_mps) == ("impulse", "sil", 4.5)
    m = metadata_from_filename("bode_mm_4mps_2.05Hz.log")
    assert (m.kind, m.controller, m.speed_mps, m.frequency_hz) == ("sine", "mm", 4.0, 2.05)
    assert metadata_from_filename("my_trial.log") is None


def test_all_thesis_recordings_read(experiment, recordings):
    assert len(recordings) == 47
    for trial in experiment.trials:
        rec = recordings[trial.file]
        assert rec.n_rows > 1000 and set(rec.names) == set(TEENSY_COLUMNS)
        named = metadata_from_filename(trial.file.name)
        assert (named.kind, named.controller) == (trial.kind, trial.controller)
        assert named.speed_mps == pytest.approx(trial.speed_mps)
