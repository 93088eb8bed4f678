"""The pyarrow fast path reads what the exact parser reads and refuses with the exact parser's words."""

from __future__ import annotations

import numpy as np
import pytest

from refbike.trials import _arrow_block
from refbike.trials.errors import RecordingError
from refbike.trials.own_csv import format_trial_csv, read_trial_csv, scan_trial_csv
from refbike.trials.reader import read_recording, scan_recording
from refbike.trials.recording import TEENSY_COLUMNS, Recording, TrialMetadata
from refbike.trials.teensy_log import read_teensy_log, scan_teensy_log

HEADER = ",".join(TEENSY_COLUMNS)


def _log(n: int, seed: int = 0) -> bytes:
    rng = np.random.default_rng(seed)
    rows = rng.uniform(-1, 1, (n, 13))
    lines = [",".join(f"{v:.5f}" for v in row) for row in rows]
    lines[3] = "," + lines[3].split(",", 1)[1]  # sil_command empty before the SIL ran
    return (HEADER + "\n" + "\n".join(lines) + "\n").encode()


def _outcome(read, data: bytes, **kw):
    try:
        rec = read(data, **kw)
    except RecordingError as exc:
        return str(exc)
    return {n: rec[n] for n in rec.names}


def _exact_only(monkeypatch) -> None:
    monkeypatch.setattr(_arrow_block, "_arrow_columns", lambda *a: None)


def test_clean_files_take_the_fast_path(monkeypatch) -> None:
    calls = []
    monkeypatch.setattr(_arrow_block, "parse_block", lambda *a, **k: calls.append(a))
    rec = read_teensy_log(_log(300), chunk_bytes=1000)
    assert rec.n_rows == 300 and rec["sil_command"][3] == 0.0 and calls == []


def _mutations(data: bytes, rng: np.random.Generator, n: int):
    pieces = [b"", b",", b",,", b"\n", b"\n\n", b"\r", b"\r\n", b"x", b"nan", b"inf", b"-", b"e", b" ", b"\t",
              b"\x00", b"\xff", b'"', b"1e400", b"+", b".", b"9999", HEADER.encode()]
    for _ in range(n):
        at = int(rng.integers(len(HEADER) + 1, len(data)))
        cut = int(rng.integers(0, 3))
        yield data[:at] + pieces[int(rng.integers(len(pieces)))] + data[at + cut:]
    yield data[:-1]                      # no final newline
    yield data + b"\n\n"                 # blank lines at the end
    yield data.replace(b"\n", b"\r\n")   # Windows line ends
    yield data[: len(data) // 2]         # truncated mid-row


@pytest.mark.parametrize("chunk", [4 << 20, 700])
def test_fast_and_exact_paths_agree_on_every_mutation(monkeypatch, chunk) -> None:
    data = _log(60)
    rng = np.random.default_rng(7)
    cases = list(_mutations(data, rng, 150))
    fast = [_outcome(read_teensy_log, c, chunk_bytes=chunk) for c in cases]
    _exact_only(monkeypatch)
    exact = [_outcome(read_teensy_log, c, chunk_bytes=chunk) for c in cases]
    refused = 0
    for case, f, e in zip(cases, fast, exact):
        if isinstance(e, str):
            refused += 1
            assert f == e, case
        else:
            assert not isinstance(f, str), (f, case)
            for name in e:
                np.testing.assert_array_equal(f[name], e[name])
    assert 50 < refused < len(cases)  # the mutations exercise both outcomes


def test_own_csv_fast_and_exact_agree(monkeypatch) -> None:
    rec = Recording.from_arrays(100.0, TrialMetadata(kind="sine"), lean_rate=np.linspace(-1, 1, 80),
                                hand_torque=np.cos(np.arange(80.0)))
    data = format_trial_csv(rec).encode()
    start = data.index(b"\n0,") + 1
    rng = np.random.default_rng(3)
    cases = [data[:at] + p + data[at + 1:] for at, p in
             ((int(rng.integers(start, len(data))), [b",", b"x", b"\n", b"-", b"9"][int(rng.integers(5))])
              for _ in range(80))]
    fast = [_outcome(read_trial_csv, c) for c in cases]
    _exact_only(monkeypatch)
    exact = [_outcome(read_trial_csv, c) for c in cases]
    for f, e in zip(fast, exact):
        assert type(f) is type(e) and (f == e if isinstance(e, str) else all(np.array_equal(f[n], e[n]) for n in e))


def _summary(scan, read, data: bytes, **kw):
    try:
        s = scan(data, **kw)
    except RecordingError as exc:
        with pytest.raises(RecordingError) as info:
            read(data, **kw)
        assert str(info.value) == str(exc)
        return None
    rec = read(data, **kw)
    assert (s.names, s.n_rows, s.sample_rate_hz, s.metadata, s.name) == (
        rec.names, rec.n_rows, rec.sample_rate_hz, rec.metadata, rec.name)
    return s


def test_scans_say_what_reads_say() -> None:
    data = _log(200)
    rng = np.random.default_rng(11)
    results = [_summary(scan_teensy_log, read_teensy_log, c, chunk_bytes=500) for c in _mutations(data, rng, 40)]
    assert any(r is None for r in results) and any(r is not None for r in results)
    assert _summary(scan_recording, read_recording, data, name="eigen_mm_sil6.5n2_10.8kph.log").metadata.speed_mps == 3.0
    rec = Recording.from_arrays(50.0, TrialMetadata(kind="impulse"), lean_rate=np.zeros(30))
    text = format_trial_csv(rec)
    no_rate = text.replace("# sample_rate_hz = 50.0\n", "")
    assert _summary(scan_trial_csv, read_trial_csv, no_rate.encode()).sample_rate_hz == pytest.approx(50.0)
    # a time step going back is found across a block boundary, reported after every block passed
    lines = text.splitlines()
    lines[20] = "0.1" + lines[20][lines[20].index(","):]
    assert _summary(scan_trial_csv, read_trial_csv, ("\n".join(lines) + "\n").encode(), chunk_bytes=200) is None
    lines = text.splitlines()
    lines[-1] = "0" + lines[-1][lines[-1].index(","):]  # and in the last block, after a block boundary
    assert _summary(scan_trial_csv, read_trial_csv, ("\n".join(lines) + "\n").encode(), chunk_bytes=200) is None
