"""Typed exceptions of :mod:`refbike.trials`.

Every error is a :class:`ValueError` so callers that only know the standard library still catch
it, and every message names the file, line, column or field at fault.
"""

from __future__ import annotations

__all__ = ["TrialsError", "RecordingError", "ManifestError", "FitRefused"]


class TrialsError(ValueError):
    """Base class of all errors raised by :mod:`refbike.trials`."""


class RecordingError(TrialsError):
    """A recording file (Teensy log or RefBike CSV) is refused.

    Parameters
    ----------
    source : str
        File name (or ``"<bytes>"``) of the recording.
    reason : str
        What is wrong, in words a lab member can act on.
    line : int, optional
        1-based line number in the file (the header is line 1 of a Teensy log).
    column : int, optional
        1-based column number.
    column_name : str, optional
        Name of the column from the header, when known.
    """

    def __init__(self, source: str, reason: str, line: int | None = None, column: int | None = None,
                 column_name: str | None = None) -> None:
        self.source = source
        self.reason = reason
        self.line = line
        self.column = column
        self.column_name = column_name
        where = source
        if line is not None:
            where += f": line {line}"
        if column is not None:
            where += f", column {column}"
            if column_name:
                where += f" ({column_name})"
        super().__init__(f"{where}: {reason}")


class ManifestError(TrialsError):
    """An experiment manifest or analysis-window file is refused.

    Parameters
    ----------
    field : str
        Dotted path of the field at fault, e.g. ``"trials[3].speed_mps"``, prefixed by the file.
    reason : str
        What is wrong.
    """

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")


class FitRefused(TrialsError):
    """An estimator refuses to report a result because its model does not describe the data."""

    def __init__(self, reason: str) -> None:
        self.reason = reason
        super().__init__(reason)
