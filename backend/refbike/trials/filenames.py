"""Trial metadata from the thesis's file names.

``eigen_{mm|normal}_sil6.5n2_{speed}kph.log``: impulse trial at ``speed`` km/h;
``bode_{mm|normal}_{speed}mps_{f}Hz.log``: sine trial at ``speed`` m/s and ``f`` Hz.
``mm`` means model matching on (controller ``"mm"``), ``normal`` off (``"sil"``).
"""

from __future__ import annotations

import re
from pathlib import PurePath

from .recording import TrialMetadata

__all__ = ["metadata_from_filename"]

_IMPULSE = re.compile(r"^eigen_(?P<ctrl>mm|normal)_.*?(?P<speed>\d+(?:\.\d+)?)kph(?:\.\w+)?$")
_SINE = re.compile(r"^bode_(?P<ctrl>mm|normal)_(?P<speed>\d+(?:\.\d+)?)mps_(?P<freq>\d+(?:\.\d+)?)Hz(?:\.\w+)?$")
_CONTROLLER = {"mm": "mm", "normal": "sil"}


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
