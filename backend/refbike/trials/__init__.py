"""Trials: reading recordings, segmentation, weave fits and Bode gains (pure numerics, no web/DB).

Modules: :mod:`.teensy_log` (reader) and :mod:`.teensy_writer` (the Teensy log format, also used
by the device bridge), :mod:`.own_csv` (format in ``FORMAT.md``), :mod:`.reader`,
:mod:`.recording`, :mod:`.filenames`, :mod:`.manifest`, :mod:`.windows`, :mod:`.segmentation`,
:mod:`.weave_fit`, :mod:`.frequency_response`, :mod:`.analysis`, :mod:`.errors`.

The names below load their module on first use, so the device bridge can import the log format
(``refbike.trials.teensy_writer``) without loading scipy for the fits.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_HOME = {
    "TrialsError": "errors", "RecordingError": "errors", "ManifestError": "errors", "FitRefused": "errors",
    "Recording": "recording", "RecordingSummary": "recording", "TrialMetadata": "recording",
    "read_recording": "reader", "scan_recording": "reader",
    "Experiment": "manifest", "Trial": "manifest", "SilGains": "manifest", "MatchingSpec": "manifest",
    "load_experiment": "manifest", "load_windows": "manifest",
    "Window": "windows", "override_window": "windows", "detect_impulses": "segmentation",
    "detect_sine_segments": "segmentation", "segment_recording": "segmentation",
    "WeaveFit": "weave_fit", "fit_weave": "weave_fit", "ResponsePoint": "frequency_response",
    "sine_fit_response": "frequency_response", "fft_response": "frequency_response",
    "identify_frequency": "frequency_response",
}

__all__ = list(_HOME)

if TYPE_CHECKING:
    from .errors import FitRefused, ManifestError, RecordingError, TrialsError
    from .frequency_response import ResponsePoint, fft_response, identify_frequency, sine_fit_response
    from .manifest import Experiment, MatchingSpec, SilGains, Trial, load_experiment, load_windows
    from .reader import read_recording, scan_recording
    from .recording import Recording, RecordingSummary, TrialMetadata
    from .segmentation import detect_impulses, detect_sine_segments, segment_recording
    from .weave_fit import WeaveFit, fit_weave
    from .windows import Window, override_window


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{home}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
