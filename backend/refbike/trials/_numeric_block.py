"""Fast, exact parsing of comma-separated numeric text blocks (shared by both file readers).

The fast path converts a whole block of lines with one ``np.fromstring`` call after cheap
whole-block checks (allowed bytes, field counts per line, empty cells). Only when one of them
fails does the slow path walk the block line by line to name the first bad line and column.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from .errors import RecordingError
from .recording import COLUMN_UNITS, PLAUSIBLE_RANGE

__all__ = ["parse_block", "check_ranges"]

#: bytes a numeric CSV body may contain (``nan``/``inf`` letters so the slow path can name them)
_ALLOWED = b"0123456789.,-+eE \t\r\nnaNAifIF"
_COMMA, _NEWLINE = 44, 10


def _locate(block: bytes, first_line: int, names: Sequence[str], allow_empty_first: bool, source: str) -> RecordingError:
    """Walk ``block`` line by line and describe its first defect precisely."""
    ncol = len(names)
    for offset, raw in enumerate(block.split(b"\n")):
        lineno = first_line + offset
        line = raw.rstrip(b"\r")
        if not line.strip() and offset == block.count(b"\n"):
            continue  # after the final newline
        bad = [i for i, b in enumerate(line) if b < 32 and b not in (9,) or b > 126]
        if bad:
            col = line[: bad[0]].count(b",") + 1
            return RecordingError(source, f"binary data (byte 0x{line[bad[0]]:02x}) where text was expected; "
                                  "is this a Teensy log or RefBike CSV?", lineno, col, _name(names, col))
        if not line.strip():
            return RecordingError(source, "empty line inside the data", lineno)
        cells = line.split(b",")
        for col, cell in enumerate(cells[:ncol], start=1):
            text = cell.strip().decode("ascii")
            if not text:
                if col == 1 and allow_empty_first:
                    continue
                return RecordingError(source, "empty cell", lineno, col, _name(names, col))
            try:
                value = float(text)
            except ValueError:
                return RecordingError(source, f"{text[:40]!r} is not a number", lineno, col, _name(names, col))
            if not math.isfinite(value):
                return RecordingError(source, f"{text!r} is not a finite number", lineno, col, _name(names, col))
        if len(cells) != ncol:
            hint = " (file truncated?)" if len(cells) < ncol and offset >= block.count(b"\n") - 1 else ""
            return RecordingError(source, f"has {len(cells)} columns, the header has {ncol}{hint}", lineno,
                                  min(len(cells), ncol + 1))
    return RecordingError(source, "could not be parsed as numbers", first_line)


def _name(names: Sequence[str], col: int) -> str | None:
    return names[col - 1] if 1 <= col <= len(names) else None


def parse_block(block: bytes, first_line: int, names: Sequence[str], *, allow_empty_first: bool = False,
                source: str = "<bytes>") -> NDArray[np.float64]:
    """Parse complete lines of comma-separated numbers.

    Parameters
    ----------
    block : bytes
        Whole lines; the last may lack its newline.
    first_line : int
        1-based line number of the first line of ``block`` in the file (for messages).
    names : sequence of str
        Column names from the header; fixes the number of columns.
    allow_empty_first : bool
        Teensy logs leave the first field (``sil_command``) empty before the SIL controller ran;
        such a cell reads as 0.0, as in the thesis's own parser.
    source : str
        File name for messages.

    Returns
    -------
    ndarray, shape (n_lines, len(names))

    Raises
    ------
    RecordingError
        Naming the first bad line and column.
    """
    ncol = len(names)
    if b"\r" in block:
        block = block.replace(b"\r", b"")
    if block.endswith(b"\n\n") or not block.endswith(b"\n"):
        block = block.rstrip(b"\n") + b"\n"  # tolerate blank lines at the end of the file
    if block == b"\n":
        return np.empty((0, ncol))
    u8 = np.frombuffer(block, dtype=np.uint8)
    newlines = np.flatnonzero(u8 == _NEWLINE)
    n_lines = int(newlines.size)
    fail = lambda: _locate(block, first_line, names, allow_empty_first, source)  # noqa: E731
    if block.translate(None, _ALLOWED):
        raise fail()
    line_starts = np.concatenate(([0], newlines[:-1] + 1))
    empty_first = u8[line_starts] == _COMMA
    if empty_first.any() and not allow_empty_first:
        raise fail()
    commas = np.flatnonzero(u8 == _COMMA)
    per_line = np.searchsorted(commas, newlines)
    if (not np.array_equal(per_line, (ncol - 1) * np.arange(1, n_lines + 1))
            or (commas.size > 1 and (np.diff(commas) == 1).any())        # ",," empty cell
            or (u8[newlines - 1] == _COMMA).any()                        # ",\n" empty last cell
            or (u8[line_starts] == _NEWLINE).any()):                     # empty line
        raise fail()
    if empty_first.any():
        block = (b"\n" + block).replace(b"\n,", b"\n0,")[1:]
    text = block[:-1].replace(b"\n", b",").decode("ascii")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            values = np.fromstring(text, dtype=np.float64, sep=",")
        except (ValueError, DeprecationWarning):
            raise fail() from None
    if values.size != n_lines * ncol:
        raise fail()
    values = values.reshape(n_lines, ncol)
    if not np.isfinite(values).all():
        row, col = np.argwhere(~np.isfinite(values))[0]
        raise RecordingError(source, f"{float(values[row, col])!r} is not a finite number", first_line + int(row), int(col) + 1,
                             names[col])
    return values


def check_ranges(values: NDArray[np.float64], names: Sequence[str], first_line: int, source: str) -> None:
    """Refuse physically impossible values (see :data:`PLAUSIBLE_RANGE`), naming the first one."""
    for col, name in enumerate(names):
        bounds = PLAUSIBLE_RANGE.get(name)
        if bounds is None or values.shape[0] == 0:
            continue
        lo, hi = bounds
        column = values[:, col]
        bad = np.flatnonzero((column < lo) | (column > hi))
        if bad.size:
            row = int(bad[0])
            unit = COLUMN_UNITS.get(name, "")
            raise RecordingError(source, f"value {float(column[row])!r} {unit} is impossible for {name} "
                                 f"(allowed {lo:g} to {hi:g})", first_line + row, col + 1, name)
