"""Trials: reading recordings, segmentation, weave fits and Bode gains (pure numerics, no web/DB).

Modules: :mod:`.teensy_log`, :mod:`.own_csv` (format in ``FORMAT.md``), :mod:`.reader`,
:mod:`.recording`, :mod:`.filenames`, :mod:`.manifest`, :mod:`.windows`, :mod:`.segmentation`,
:mod:`.weave_fit`, :mod:`.frequency_response`, :mod:`.analysis`, :mod:`.errors`.
"""

from .errors import FitRefused, ManifestError, RecordingError, TrialsError
from .frequency_response import ResponsePoint, fft_response, identify_frequency, sine_fit_response
from .manifest import Experiment, MatchingSpec, SilGains, Trial, load_experiment, load_windows
from .reader import read_recording
from .recording import Recording, TrialMetadata
from .segmentation import detect_impulses, detect_sine_segments, segment_recording
from .weave_fit import WeaveFit, fit_weave
from .windows import Window, override_window

__all__ = [
    "TrialsError", "RecordingError", "ManifestError", "FitRefused",
    "Recording", "TrialMetadata", "read_recording",
    "Experiment", "Trial", "SilGains", "MatchingSpec", "load_experiment", "load_windows",
    "Window", "override_window", "detect_impulses", "detect_sine_segments", "segment_recording",
    "WeaveFit", "fit_weave", "ResponsePoint", "sine_fit_response", "fft_response", "identify_frequency",
]
