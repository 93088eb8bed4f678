"""RefBike's own trial CSV format (see ``FORMAT.md`` beside this module).

A metadata header of ``# key = value`` lines, a column header starting with ``time_s``, then one
row per sample. Readers share the Teensy reader's block parser (pyarrow, exact fallback).
"""

from __future__ import annotations

import io
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

import numpy as np

from .errors import RecordingError
from .recording import COLUMN_UNITS, Recording, RecordingSummary, TrialMetadata
from .teensy_log import CHUNK_BYTES, _open, iter_checked_blocks, read_columns

__all__ = ["MAGIC", "FORMAT_VERSION", "read_trial_csv", "scan_trial_csv", "write_trial_csv", "format_trial_csv"]

MAGIC = "# refbike-trial"
FORMAT_VERSION = 1
_META_KEYS = ("sample_rate_hz", "kind", "controller", "speed_mps", "frequency_hz", "name", "notes")
_MAX_HEADER_LINES = 64


def _parse_meta(lines: list[tuple[int, str]], source: str) -> dict[str, str]:
    meta: dict[str, str] = {}
    for lineno, text in lines:
        body = text[1:].strip()
        if "=" not in body:
            raise RecordingError(source, f"metadata line must be '# key = value', got {text.strip()!r}", lineno)
        key, value = (s.strip() for s in body.split("=", 1))
        if key not in _META_KEYS:
            raise RecordingError(source, f"unknown metadata key {key!r} (known: {', '.join(_META_KEYS)})", lineno)
        if key in meta:
            raise RecordingError(source, f"metadata key {key!r} given twice", lineno)
        meta[key] = value
    return meta


def _number(meta: dict[str, str], key: str, source: str, where: dict[str, int]) -> float | None:
    if key not in meta or meta[key] == "":
        return None
    try:
        value = float(meta[key])
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise RecordingError(source, f"{key} must be a positive number, got {meta[key]!r}", where[key])
    return value


def _read_header(stream: BinaryIO, name: str) -> tuple[dict[str, str], dict[str, int], tuple[str, ...], int]:
    """Metadata, the line of each key, the column names and the column header's line number."""
    first = stream.readline(4096)
    try:
        text = first.decode("ascii")
    except UnicodeDecodeError:
        raise RecordingError(name, "first line is not text (binary file?)", 1) from None
    if not text.startswith(MAGIC):
        raise RecordingError(name, f"first line must be '{MAGIC} {FORMAT_VERSION}'", 1)
    version = text[len(MAGIC):].strip()
    if version != str(FORMAT_VERSION):
        raise RecordingError(name, f"format version {version!r} is not supported (expected {FORMAT_VERSION})", 1)
    meta_lines: list[tuple[int, str]] = []
    lineno = 1
    while True:
        raw = stream.readline(4096)
        lineno += 1
        if not raw:
            raise RecordingError(name, "ends before the column header (truncated?)", lineno)
        try:
            line = raw.decode("ascii")
        except UnicodeDecodeError:
            raise RecordingError(name, "header line is not text", lineno) from None
        if not line.startswith("#"):
            break
        meta_lines.append((lineno, line))
        if len(meta_lines) > _MAX_HEADER_LINES:
            raise RecordingError(name, "too many metadata lines", lineno)
    meta = _parse_meta(meta_lines, name)
    where = {ln_text[1:].split("=", 1)[0].strip(): ln for ln, ln_text in meta_lines}
    names = tuple(n.strip() for n in line.strip().split(","))
    if names[0] != "time_s":
        raise RecordingError(name, f"first column must be time_s, got {names[0]!r}", lineno, 1)
    for col, col_name in enumerate(names, start=1):
        if col_name not in COLUMN_UNITS:
            raise RecordingError(name, f"unknown column {col_name!r} (known: {', '.join(COLUMN_UNITS)})", lineno, col)
        if names.index(col_name) != col - 1:
            raise RecordingError(name, f"column {col_name!r} appears twice", lineno, col)
    if len(names) < 2:
        raise RecordingError(name, "no data column after time_s", lineno)
    return meta, where, names, lineno


def _not_increasing(time: np.ndarray, previous: float | None) -> int | None:
    """Index in ``time`` of the first sample not after the one before it (``previous`` ends the block before)."""
    if previous is not None and time.size and not time[0] > previous:
        return 0
    steps = np.diff(time)
    if steps.size and not (steps > 0).all():
        return int(np.flatnonzero(steps <= 0)[0]) + 1
    return None


def _file_metadata(meta: dict[str, str], where: dict[str, int], name: str, first_line: int,
                   time: Callable[[], np.ndarray], metadata: TrialMetadata | None) -> tuple[float, TrialMetadata]:
    """The sample rate (the header's, else from the median step of ``time()``) and the merged metadata."""
    try:
        rate = _number(meta, "sample_rate_hz", name, where)
        if rate is None:
            steps = np.diff(time())
            if steps.size == 0:
                raise RecordingError(name, "sample_rate_hz missing and only one row", first_line)
            rate = float(1.0 / np.median(steps))
        file_meta = TrialMetadata(kind=meta.get("kind") or None, controller=meta.get("controller") or None,
                                  speed_mps=_number(meta, "speed_mps", name, where),
                                  frequency_hz=_number(meta, "frequency_hz", name, where), source="file")
    except ValueError as exc:
        if isinstance(exc, RecordingError):
            raise
        raise RecordingError(name, str(exc)) from None
    return rate, file_meta.merged(metadata)


def read_trial_csv(source: str | os.PathLike[str] | bytes | BinaryIO, *, metadata: TrialMetadata | None = None,
                   chunk_bytes: int = CHUNK_BYTES) -> Recording:
    """Read a RefBike trial CSV.

    Parameters
    ----------
    source : path, bytes or binary stream
    metadata : TrialMetadata, optional
        Fills fields the file leaves out (the file's own metadata wins).
    chunk_bytes : int
        Read size; memory beyond the result is about twice this.

    Raises
    ------
    RecordingError
        Naming the line and column at fault; nothing is returned on error.
    """
    stream, name, owned = _open(source)
    try:
        meta, where, names, lineno = _read_header(stream, name)
        values = read_columns(stream, names, lineno + 1, name, allow_empty_first=False, chunk_bytes=chunk_bytes)
    finally:
        if owned:
            stream.close()
    time = values[0]
    row = _not_increasing(time, None)
    if row is not None:
        raise RecordingError(name, "time_s must increase from row to row", lineno + 1 + row, 1, "time_s")
    rate, file_meta = _file_metadata(meta, where, name, lineno + 1, lambda: time, metadata)
    columns = dict(zip(names[1:], values[1:]))
    return Recording(columns=columns, sample_rate_hz=rate, metadata=file_meta, time_s=time,
                     name=meta.get("name") or Path(name).name)


def scan_trial_csv(source: str | os.PathLike[str] | bytes | BinaryIO, *, metadata: TrialMetadata | None = None,
                   chunk_bytes: int = CHUNK_BYTES) -> RecordingSummary:
    """Check a RefBike trial CSV exactly as :func:`read_trial_csv` does, keeping no samples.

    Memory stays near two read blocks, except for a file without ``sample_rate_hz``, whose rate
    comes from the median time step (its time column is kept, 8 bytes a row).

    Raises
    ------
    RecordingError
        As :func:`read_trial_csv`, with the same message.
    """
    stream, name, owned = _open(source)
    try:
        meta, where, names, lineno = _read_header(stream, name)
        keep_time = not meta.get("sample_rate_hz")
        times: list[np.ndarray] = []
        rows, previous, bad_line = 0, None, None
        for _, columns in iter_checked_blocks(stream, names, lineno + 1, name, allow_empty_first=False,
                                              chunk_bytes=chunk_bytes):
            time = columns[0]
            row = _not_increasing(time, previous)
            if row is not None and bad_line is None:
                bad_line = lineno + 1 + rows + row  # reported once every block has passed, as when reading
            if keep_time:
                times.append(time)
            rows += time.shape[0]
            previous = float(time[-1]) if time.size else previous
    finally:
        if owned:
            stream.close()
    if rows == 0:
        raise RecordingError(name, "no data rows after the header (empty or truncated file)", lineno + 1)
    if bad_line is not None:
        raise RecordingError(name, "time_s must increase from row to row", bad_line, 1, "time_s")
    rate, file_meta = _file_metadata(meta, where, name, lineno + 1, lambda: np.concatenate(times), metadata)
    return RecordingSummary(names=names[1:], n_rows=rows, sample_rate_hz=rate, metadata=file_meta,
                            name=meta.get("name") or Path(name).name)


def format_trial_csv(recording: Recording) -> str:
    """Render ``recording`` in the RefBike CSV format (exact round trip to ~1e-12 relative)."""
    md = recording.metadata
    out = io.StringIO()
    out.write(f"{MAGIC} {FORMAT_VERSION}\n")
    out.write(f"# sample_rate_hz = {recording.sample_rate_hz!r}\n")
    for key in ("kind", "controller", "speed_mps", "frequency_hz"):
        value = getattr(md, key)
        if value is not None:
            out.write(f"# {key} = {value}\n")
    if recording.name:
        out.write(f"# name = {recording.name.replace(chr(10), ' ')}\n")
    names = [n for n in recording.names if n != "time_s"]
    out.write(",".join(["time_s", *names]) + "\n")
    table = np.column_stack([recording.time(), *(recording[n] for n in names)])
    np.savetxt(out, table, delimiter=",", fmt="%.12g")
    return out.getvalue()


def write_trial_csv(recording: Recording, path: str | os.PathLike[str]) -> None:
    """Write ``recording`` atomically: the file appears complete or not at all."""
    path = Path(path)
    text = format_trial_csv(recording)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="ascii", newline="\n") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
