"""One entry point for any recording file: sniff the format, attach metadata."""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

from .errors import RecordingError
from .filenames import metadata_from_filename
from .own_csv import MAGIC, read_trial_csv, scan_trial_csv, write_trial_csv
from .recording import Recording, RecordingSummary, TrialMetadata
from .teensy_log import DEFAULT_SAMPLE_RATE_HZ, read_teensy_log, scan_teensy_log

__all__ = ["read_recording", "scan_recording", "convert_to_trial_csv"]


def _head(source: str | os.PathLike[str] | bytes, name: str | None) -> tuple[bytes, str]:
    if isinstance(source, (bytes, bytearray)):
        return bytes(source[:64]), name or "<bytes>"
    path = Path(source)
    try:
        with open(path, "rb") as fh:
            return fh.read(64), name or path.name
    except OSError as exc:
        raise RecordingError(str(path), f"cannot be read: {exc.strerror or exc}") from None


def read_recording(source: str | os.PathLike[str] | bytes, *, metadata: TrialMetadata | None = None,
                   sample_rate_hz: float | None = None, name: str | None = None) -> Recording:
    """Read a Teensy log or a RefBike CSV, whichever ``source`` is.

    Metadata precedence: ``metadata`` (manifest or upload form) over the file's own header over
    the thesis file name.

    Parameters
    ----------
    source : path or bytes
    metadata : TrialMetadata, optional
    sample_rate_hz : float, optional
        For Teensy logs (default 100 Hz); RefBike CSV files carry their own.
    name : str, optional
        File name for an upload given as bytes (used for messages and the name pattern).

    Raises
    ------
    RecordingError
    """
    head, label = _head(source, name)
    from_name = metadata_from_filename(label)
    if head.startswith(MAGIC.encode()):
        rec = read_trial_csv(source, metadata=metadata)
        return rec.with_metadata(rec.metadata.merged(from_name))
    meta = (metadata or TrialMetadata()).merged(from_name)
    rec = read_teensy_log(source, sample_rate_hz=sample_rate_hz or DEFAULT_SAMPLE_RATE_HZ, metadata=meta)
    return rec if not name else Recording(rec.columns, rec.sample_rate_hz, rec.metadata, rec.time_s, name)


def scan_recording(source: str | os.PathLike[str] | bytes, *, metadata: TrialMetadata | None = None,
                   sample_rate_hz: float | None = None, name: str | None = None) -> RecordingSummary:
    """Check a recording exactly as :func:`read_recording` does, in bounded memory, keeping no samples.

    For an upload, which needs the verdict and the metadata, not the arrays: a file of any size
    is checked with about two read blocks (4 MB each) in memory. Parameters as
    :func:`read_recording`.

    Returns
    -------
    RecordingSummary
        The columns, row count, sample rate and metadata :func:`read_recording` would give.

    Raises
    ------
    RecordingError
        With the message :func:`read_recording` would give.
    """
    head, label = _head(source, name)
    from_name = metadata_from_filename(label)
    if head.startswith(MAGIC.encode()):
        summary = scan_trial_csv(source, metadata=metadata)
        return summary.with_metadata(summary.metadata.merged(from_name))
    meta = (metadata or TrialMetadata()).merged(from_name)
    summary = scan_teensy_log(source, sample_rate_hz=sample_rate_hz or DEFAULT_SAMPLE_RATE_HZ, metadata=meta)
    return summary if not name else replace(summary, name=name)


def convert_to_trial_csv(source: str | os.PathLike[str], target: str | os.PathLike[str], *,
                         metadata: TrialMetadata | None = None) -> Recording:
    """Read any recording and write it as RefBike CSV; a refused source leaves no target file."""
    rec = read_recording(source, metadata=metadata)
    write_trial_csv(rec, target)
    return rec
