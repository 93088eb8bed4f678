"""Writer for the Teensy log format (the reader is :mod:`.teensy_log`).

The format (domain brief section 4): the header line :data:`TEENSY_HEADER`, then one row per
100 Hz loop of the 13 :data:`~refbike.trials.recording.TEENSY_COLUMNS`, comma separated, 5
decimals, ``\\n`` line ends, no time column. Values are printed as the firmware prints them
(``%.5f``: a tiny negative value gives ``-0.00000``), so a real log read and written again is
reproduced byte for byte. The device bridge and the simulator write through this module.
"""

from __future__ import annotations

import io
import math
import os
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import IO

import numpy as np
from numpy.typing import ArrayLike

from .recording import TEENSY_COLUMNS, Recording

__all__ = ["TEENSY_HEADER", "format_teensy_row", "format_teensy_rows", "format_teensy_log", "TeensyLogWriter",
           "write_teensy_log"]

#: The header line of a current (13-column) Teensy log, without its newline.
TEENSY_HEADER = ",".join(TEENSY_COLUMNS)


def format_teensy_row(values: Sequence[float]) -> str:
    """One log line without its newline: the 13 values with 5 decimals.

    A non-finite value (a float32 NaN from the wire) is written as 0.0, since the reader refuses
    non-finite cells.

    Raises
    ------
    ValueError
        If ``values`` does not hold one value per column.
    """
    if len(values) != len(TEENSY_COLUMNS):
        raise ValueError(f"a Teensy row has {len(TEENSY_COLUMNS)} values, got {len(values)}")
    return ",".join(f"{v if math.isfinite(v) else 0.0:.5f}" for v in values)


def format_teensy_rows(table: ArrayLike) -> str:
    """Many log lines, each ending in ``\\n``; ``table`` has shape (n_rows, 13).

    Raises
    ------
    ValueError
        If ``table`` is not two-dimensional with one column per Teensy column.
    """
    data = np.asarray(table, dtype=np.float64)
    if data.ndim != 2 or data.shape[1] != len(TEENSY_COLUMNS):
        raise ValueError(f"a Teensy table has shape (n, {len(TEENSY_COLUMNS)}), got {data.shape}")
    data = np.where(np.isfinite(data), data, 0.0)
    buf = io.StringIO()
    np.savetxt(buf, data, fmt="%.5f", delimiter=",")
    return buf.getvalue()


def format_teensy_log(recording: Recording) -> str:
    """``recording`` as Teensy log text (header and rows); it must hold the 13 Teensy columns."""
    return TEENSY_HEADER + "\n" + format_teensy_rows(np.column_stack([recording[c] for c in TEENSY_COLUMNS]))


class TeensyLogWriter:
    """Writes a Teensy log atomically: rows go to ``path.part``, :meth:`close` renames it.

    Parameters
    ----------
    path : path
        The final file; its folder must exist.

    Attributes
    ----------
    rows_written : int
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._part = self.path.with_name(self.path.name + ".part")
        self._file: IO[str] | None = open(self._part, "w", encoding="ascii", newline="\n")
        self._file.write(TEENSY_HEADER + "\n")
        self.rows_written = 0
        self._lock = threading.Lock()  # rows arrive from a recorder thread, close() from another

    def write_row(self, values: Sequence[float]) -> None:
        """Append one row (ignored after :meth:`close`)."""
        line = format_teensy_row(values) + "\n"
        with self._lock:
            if self._file is None:
                return
            self._file.write(line)
            self.rows_written += 1

    def write_rows(self, table: ArrayLike) -> None:
        """Append rows of shape (n_rows, 13) (ignored after :meth:`close`)."""
        text = format_teensy_rows(table)
        with self._lock:
            if self._file is None:
                return
            self._file.write(text)
            self.rows_written += text.count("\n")

    def close(self) -> Path:
        """Flush, fsync and rename into place; return the final path."""
        with self._lock:
            if self._file is not None:
                self._file.flush()
                os.fsync(self._file.fileno())
                self._file.close()
                self._file = None
                os.replace(self._part, self.path)
        return self.path

    def abort(self) -> None:
        """Drop the partial file; nothing appears at ``path``."""
        with self._lock:
            if self._file is not None:
                self._file.close()
                self._file = None
                self._part.unlink(missing_ok=True)


def write_teensy_log(recording: Recording, path: str | os.PathLike[str]) -> Path:
    """Write ``recording`` as a Teensy log file, atomically (folders are created); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    table = np.column_stack([recording[c] for c in TEENSY_COLUMNS])
    writer = TeensyLogWriter(path)
    try:
        writer.write_rows(table)
    except BaseException:
        writer.abort()
        raise
    return writer.close()
