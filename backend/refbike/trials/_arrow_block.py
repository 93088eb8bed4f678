"""Fast parsing of a block of numeric CSV lines with pyarrow's CSV reader.

pyarrow converts a clean block (the usual case) at its own speed. It is trusted only when the
block is unambiguous: it parsed, one row per line, no empty cell but a Teensy log's leading
``sil_command``, every value finite and physically possible. Anything else, and the block goes
to the exact line-by-line parser of :mod:`._numeric_block`, which then names the first bad line
and column (or, where the two parsers differ on what they accept, decides). So the messages and
the accepted files are those of the exact parser, and the fast path only makes clean files fast.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
from numpy.typing import NDArray

from ._numeric_block import check_ranges, parse_block
from .recording import PLAUSIBLE_RANGE

__all__ = ["parse_checked_block"]

_PARSE = pacsv.ParseOptions(delimiter=",", quote_char=False, escape_char=False, newlines_in_values=False,
                            ignore_empty_lines=False)


@lru_cache(maxsize=16)
def _options(names: tuple[str, ...]) -> tuple[pacsv.ReadOptions, pacsv.ConvertOptions]:
    read = pacsv.ReadOptions(column_names=list(names), use_threads=True)
    convert = pacsv.ConvertOptions(column_types={n: pa.float64() for n in names}, null_values=[""],
                                   strings_can_be_null=False, quoted_strings_can_be_null=False)
    return read, convert


def _to_numpy(column: pa.ChunkedArray) -> NDArray[np.float64]:
    """A float64 column as one numpy array, empty cells as 0.0.

    Read from the Arrow buffers directly: ``to_numpy`` would import pandas (50 MB) on first use.
    """
    parts = []
    for chunk in column.chunks:
        validity, data = chunk.buffers()
        values = np.frombuffer(data, dtype=np.float64, count=len(chunk), offset=chunk.offset * 8)
        if chunk.null_count:
            bits = np.unpackbits(np.frombuffer(validity, dtype=np.uint8), bitorder="little")
            values = np.where(bits[chunk.offset: chunk.offset + len(chunk)].astype(bool), values, 0.0)
        parts.append(values)
    if len(parts) == 1:
        return parts[0]
    return np.concatenate(parts) if parts else np.empty(0)


def _arrow_columns(block: bytes, names: tuple[str, ...], allow_empty_first: bool) -> list[NDArray[np.float64]] | None:
    """The block's columns if pyarrow reads it cleanly, else None (the exact parser decides).

    Without quoting, with empty lines refused and no lone CR (which ends a row for pyarrow, not
    for the exact parser), a table pyarrow accepts has exactly one row per line.
    """
    if not block or b"\r" in block and block.count(b"\r") != block.count(b"\r\n"):
        return None
    read, convert = _options(names)
    try:
        table = pacsv.read_csv(pa.py_buffer(block), read_options=read, parse_options=_PARSE, convert_options=convert)
    except (pa.ArrowException, ValueError):
        return None
    columns: list[NDArray[np.float64]] = []
    for i, (name, column) in enumerate(zip(names, table.columns)):
        if column.null_count and (i != 0 or not allow_empty_first):
            return None
        values = _to_numpy(column)
        bounds = PLAUSIBLE_RANGE.get(name)
        if bounds is None:
            if not np.isfinite(values).all():
                return None
        # min and max propagate NaN, so these two comparisons refuse NaN, infinities and impossible values
        elif values.size and not (values.min() >= bounds[0] and values.max() <= bounds[1]):
            return None
        columns.append(values)
    return columns


def parse_checked_block(block: bytes, first_line: int, names: Sequence[str], *, allow_empty_first: bool,
                        source: str) -> tuple[list[NDArray[np.float64]], int]:
    """Parse and check whole lines of comma-separated numbers; one array per column.

    Parameters
    ----------
    block : bytes
        Whole lines; the last may lack its newline.
    first_line : int
        1-based line number of the block's first line in the file (for messages).
    names : sequence of str
        Column names from the header.
    allow_empty_first : bool
        An empty first cell reads as 0.0 (a Teensy log's ``sil_command`` before the SIL ran).
    source : str
        File name for messages.

    Returns
    -------
    columns : list of ndarray
        One float64 array of the block's rows per column.
    newlines : int
        Line ends in ``block`` (the next block's first line is ``first_line + newlines``).

    Raises
    ------
    RecordingError
        Naming the first bad line and column, exactly as :func:`._numeric_block.parse_block` and
        :func:`._numeric_block.check_ranges` do.
    """
    names = tuple(names)
    columns = _arrow_columns(block, names, allow_empty_first)
    if columns is not None:  # one row per line, so no second pass over the bytes to count them
        return columns, columns[0].shape[0] - (not block.endswith(b"\n"))
    values = parse_block(block, first_line, names, allow_empty_first=allow_empty_first, source=source)
    check_ranges(values, names, first_line, source)
    return [np.ascontiguousarray(values[:, i]) for i in range(len(names))], block.count(b"\n")
