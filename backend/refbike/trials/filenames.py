"""The thesis's file names, which carry what a Teensy log itself does not.

``eigen_{mm|normal}_sil6.5n2_{speed}kph.log``: impulse trial at ``speed`` km/h;
``bode_{mm|normal}_{speed}mps_{f}Hz.log``: sine trial at ``speed`` m/s and ``f`` Hz.
``mm`` means model matching on (controller ``"mm"``), ``normal`` off (``"sil"``).
:func:`metadata_from_filename` reads such a name, :func:`trial_file_name` makes one.
"""

from __future__ import annotations

import re
from pathlib import PurePath

from .recording import TrialMetadata

__all__ = ["metadata_from_filename", "trial_file_name"]

_IMPULSE = re.compile(r"^eigen_(?P<ctrl>mm|normal)_.*?(?P<speed>\d+(?:\.\d+)?)kph(?:\.\w+)?$")
_SINE = re.compile(r"^bode_(?P<ctrl>mm|normal)_(?P<speed>\d+(?:\.\d+)?)mps_(?P<freq>\d+(?:\.\d+)?)Hz(?:\.\w+)?$")
_CONTROLLER = {"mm": "mm", "normal": "sil"}
_NAME_OF_CONTROLLER = {v: k for k, v in _CONTROLLER.items()}


def metadata_from_filename(name: str | PurePath) -> TrialMetadata | None:
    """Parse a thesis file name.

    Parameters
    ----------
    name : str or path
        File name (directories are ignored).

    Returns
    -------
    TrialMetadata or None
        ``None`` when the name does not follow the thesis's pattern.

    Examples
    --------
    >>> metadata_from_filename("eigen_mm_sil6.5n2_10.8kph.log").speed_mps
    3.0
    >>> metadata_from_filename("bode_normal_4mps_2.05Hz.log").frequency_hz
    2.05
    """
    base = PurePath(name).name
    m = _IMPULSE.match(base)
    if m:
        return TrialMetadata(kind="impulse", controller=_CONTROLLER[m["ctrl"]],
                             speed_mps=round(float(m["speed"]) / 3.6, 6), source="filename")
    m = _SINE.match(base)
    if m:
        return TrialMetadata(kind="sine", controller=_CONTROLLER[m["ctrl"]], speed_mps=float(m["speed"]),
                             frequency_hz=float(m["freq"]), source="filename")
    return None


def trial_file_name(kind: str, controller: str, speed_mps: float, frequency_hz: float | None = None) -> str:
    """The thesis file name of a trial (the inverse of :func:`metadata_from_filename`).

    Parameters
    ----------
    kind : {"impulse", "sine"}
    controller : {"sil", "mm"}
        ``"mm"``: model matching (the gain table) on; ``"sil"``: SIL only.
    speed_mps : float
        Treadmill speed, m/s (impulse names give it in km/h, 2 decimals).
    frequency_hz : float, optional
        Sine frequency, Hz (sine trials only; 2 decimals).

    Raises
    ------
    ValueError
        Unknown kind or controller, or a sine trial without a frequency.

    Examples
    --------
    >>> trial_file_name("impulse", "mm", 3.0)
    'eigen_mm_sil6.5n2_10.8kph.log'
    >>> trial_file_name("sine", "sil", 4.0, 2.05)
    'bode_normal_4mps_2.05Hz.log'
    """
    if controller not in _NAME_OF_CONTROLLER:
        raise ValueError(f"controller must be 'sil' or 'mm', got {controller!r}")
    word = _NAME_OF_CONTROLLER[controller]
    if kind == "impulse":
        return f"eigen_{word}_sil6.5n2_{round(speed_mps * 3.6, 2):g}kph.log"
    if kind == "sine" and frequency_hz is not None:
        hz = f"{frequency_hz:.2f}".rstrip("0")
        return f"bode_{word}_{round(speed_mps, 2):g}mps_{hz}{'0' if hz.endswith('.') else ''}Hz.log"
    raise ValueError(f"kind must be 'impulse', or 'sine' with a frequency; got {kind!r}, {frequency_hz!r}")
