"""Reader for the steer-by-wire bicycle's Teensy logs.

Format (domain brief section 4): one header line naming the columns, then one row per 100 Hz loop,
comma separated, 5 decimals, no time column. Two layouts exist: the current 13 columns
(:data:`~refbike.trials.recording.TEENSY_COLUMNS`) and the older 11 columns without the IMU
accelerations. The first field (``sil_command``) may be empty in rows logged before the SIL
controller ran; it then reads as 0.0.

Files are read in blocks of whole lines, each parsed by pyarrow's CSV reader (the exact
line-by-line parser takes over for a block pyarrow refuses, to name the fault), so memory stays
near the size of the final arrays; :func:`scan_teensy_log` checks a file of any size in memory
bounded by the block size. A bad file raises :class:`~refbike.trials.errors.RecordingError`
naming the line and column and returns nothing: arrays are only assembled after the last line
passed every check.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import BinaryIO

import numpy as np

from ._arrow_block import parse_checked_block
from .errors import RecordingError
from .recording import TEENSY_COLUMNS, TEENSY_COLUMNS_11, Recording, RecordingSummary, TrialMetadata

__all__ = ["read_teensy_log", "scan_teensy_log", "parse_teensy_header", "parse_teensy_row", "iter_line_blocks", "DEFAULT_SAMPLE_RATE_HZ",
           "CHUNK_BYTES"]

DEFAULT_SAMPLE_RATE_HZ = 100.0
CHUNK_BYTES = 4 << 20
"""Read size of the block parser, bytes."""
_MAX_HEADER_BYTES = 4096


def parse_teensy_header(line: bytes, source: str) -> tuple[str, ...]:
    """Validate a Teensy header line and return its column names.

    Raises
    ------
    RecordingError
        If the header is not text, names an unknown or duplicate column, or misses columns.
    """
    try:
        text = line.decode("ascii").strip()
    except UnicodeDecodeError:
        raise RecordingError(source, "header is not text (binary file?)", 1) from None
    if not text:
        raise RecordingError(source, "empty header line; expected the Teensy column names", 1)
    names = tuple(n.strip() for n in text.split(","))
    known = set(TEENSY_COLUMNS)
    for col, name in enumerate(names, start=1):
        if name not in known:
            raise RecordingError(source, f"unknown column {name!r} (expected {', '.join(TEENSY_COLUMNS)})", 1, col)
        if names.index(name) != col - 1:
            raise RecordingError(source, f"column {name!r} appears twice", 1, col)
    if set(names) != set(TEENSY_COLUMNS) and set(names) != set(TEENSY_COLUMNS_11):
        missing = [c for c in TEENSY_COLUMNS_11 if c not in names] or [c for c in TEENSY_COLUMNS if c not in names]
        raise RecordingError(source, f"missing column(s) {', '.join(missing)}: a Teensy log has the 13 columns "
                             "of the domain brief or the older 11 (without x/y_acceleration)", 1)
    return names


def parse_teensy_row(line: str) -> tuple[float, ...] | None:
    """The 13 values of one data line of a live stream, or None for a header, blank or garbled line.

    For a serial stream, where a line cut by a reconnect is skipped rather than refused; files go
    through :func:`read_teensy_log`. An empty first field (``sil_command`` before the SIL
    controller ran) reads as 0.0, as in files.
    """
    parts = line.strip().split(",")
    if len(parts) != len(TEENSY_COLUMNS):
        return None
    if not parts[0].strip():
        parts[0] = "0"
    try:
        values = tuple(float(part) for part in parts)
    except ValueError:
        return None
    return values if all(math.isfinite(v) for v in values) else None


def iter_line_blocks(stream: BinaryIO, chunk_bytes: int = CHUNK_BYTES) -> Iterator[bytes]:
    """Yield blocks of whole lines read from ``stream`` in chunks (the last may lack its newline)."""
    carry = b""
    while True:
        chunk = stream.read(chunk_bytes)
        if not chunk:
            break
        data = carry + chunk
        cut = data.rfind(b"\n")
        if cut < 0:
            carry = data
            continue
        block, carry = data[: cut + 1], data[cut + 1:]
        yield block
    if carry:
        yield carry


def _open(source: str | os.PathLike[str] | bytes | BinaryIO) -> tuple[BinaryIO, str, bool]:
    if isinstance(source, (bytes, bytearray)):
        return io.BytesIO(bytes(source)), "<bytes>", True
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        try:
            return open(path, "rb"), str(path), True
        except OSError as exc:
            raise RecordingError(str(path), f"cannot be read: {exc.strerror or exc}") from None
    return source, getattr(source, "name", "<stream>"), False


def iter_checked_blocks(stream: BinaryIO, names: Sequence[str], first_line: int, source: str, *,
                        allow_empty_first: bool, chunk_bytes: int = CHUNK_BYTES
                        ) -> Iterator[tuple[int, list[np.ndarray]]]:
    """Yield ``(line, columns)`` per block of the numeric body: the block's first line number and
    one checked array per column. Memory stays near two blocks whatever the file size."""
    line = first_line
    for block in iter_line_blocks(stream, chunk_bytes):
        columns, newlines = parse_checked_block(block, line, names, allow_empty_first=allow_empty_first,
                                                source=source)
        yield line, columns
        line += newlines


def read_columns(stream: BinaryIO, names: Sequence[str], first_line: int, source: str, *,
                 allow_empty_first: bool, chunk_bytes: int = CHUNK_BYTES) -> list[np.ndarray]:
    """Read the numeric body after the header: one array per column. All-or-nothing."""
    parts: list[list[np.ndarray]] = [[] for _ in names]
    for _, columns in iter_checked_blocks(stream, names, first_line, source, allow_empty_first=allow_empty_first,
                                          chunk_bytes=chunk_bytes):
        for part, column in zip(parts, columns):
            part.append(column)
    if not parts[0] or sum(p.shape[0] for p in parts[0]) == 0:
        raise RecordingError(source, "no data rows after the header (empty or truncated file)", first_line)
    return [p[0] if len(p) == 1 else np.concatenate(p) for p in parts]


def count_rows(stream: BinaryIO, names: Sequence[str], first_line: int, source: str, *, allow_empty_first: bool,
               chunk_bytes: int = CHUNK_BYTES) -> int:
    """Check the numeric body as :func:`read_columns` does and return its row count, keeping no rows."""
    rows = 0
    for _, columns in iter_checked_blocks(stream, names, first_line, source, allow_empty_first=allow_empty_first,
                                          chunk_bytes=chunk_bytes):
        rows += columns[0].shape[0]
    if rows == 0:
        raise RecordingError(source, "no data rows after the header (empty or truncated file)", first_line)
    return rows


def _read_header(stream: BinaryIO, name: str) -> tuple[str, ...]:
    header = stream.readline(_MAX_HEADER_BYTES)
    if not header:
        raise RecordingError(name, "empty file")
    if not header.endswith(b"\n") and len(header) >= _MAX_HEADER_BYTES:
        raise RecordingError(name, "first line is not a Teensy header (too long or binary)", 1)
    return parse_teensy_header(header, name)


def read_teensy_log(source: str | os.PathLike[str] | bytes | BinaryIO, *,
                    sample_rate_hz: float = DEFAULT_SAMPLE_RATE_HZ, metadata: TrialMetadata | None = None,
                    chunk_bytes: int = CHUNK_BYTES) -> Recording:
    """Read a Teensy log.

    Parameters
    ----------
    source : path, bytes or binary stream
        The log (e.g. an upload's bytes).
    sample_rate_hz : float
        Loop rate, Hz (the log has no time column).
    metadata : TrialMetadata, optional
        Kind/controller/speed (from a manifest, the file name or an upload form).
    chunk_bytes : int
        Read size; memory beyond the result is about twice this.

    Returns
    -------
    Recording
        Columns in SI units; ``time_s`` is None (uniform sampling).

    Raises
    ------
    RecordingError
        Truncated, binary or non-numeric file, wrong or missing columns, NaN or impossible values;
        the message names the line and column.
    """
    stream, name, owned = _open(source)
    try:
        names = _read_header(stream, name)
        values = read_columns(stream, names, 2, name, allow_empty_first=True, chunk_bytes=chunk_bytes)
    finally:
        if owned:
            stream.close()
    return Recording(columns=dict(zip(names, values)), sample_rate_hz=float(sample_rate_hz),
                     metadata=metadata or TrialMetadata(), name=Path(name).name)


def scan_teensy_log(source: str | os.PathLike[str] | bytes | BinaryIO, *,
                    sample_rate_hz: float = DEFAULT_SAMPLE_RATE_HZ, metadata: TrialMetadata | None = None,
                    chunk_bytes: int = CHUNK_BYTES) -> RecordingSummary:
    """Check a Teensy log exactly as :func:`read_teensy_log` does, in memory bounded by ``chunk_bytes``.

    Returns
    -------
    RecordingSummary
        Columns, row count, rate and metadata; no sample is kept.

    Raises
    ------
    RecordingError
        As :func:`read_teensy_log`, with the same message.
    """
    stream, name, owned = _open(source)
    try:
        names = _read_header(stream, name)
        rows = count_rows(stream, names, 2, name, allow_empty_first=True, chunk_bytes=chunk_bytes)
    finally:
        if owned:
            stream.close()
    return RecordingSummary(names=names, n_rows=rows, sample_rate_hz=float(sample_rate_hz),
                            metadata=metadata or TrialMetadata(), name=Path(name).name)
