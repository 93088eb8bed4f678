"""The experiment manifest (contract section 2) and the analysis-window file.

``load_experiment(path)`` returns an :class:`Experiment`: the plant as a
:class:`~refbike.dynamics.parameters.ParameterSet`, the controller as plain dataclasses, the trials
with absolute file paths and, when the manifest names one, the hand-picked analysis windows.
Errors name the file and the field, e.g. ``experiment.json: trials[3].speed_mps: must be ...``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from refbike.dynamics.errors import ParameterError
from refbike.dynamics.parameters import ParameterSet, load_parameter_set, parameter_set_from_dict

from .errors import ManifestError
from .recording import CONTROLLERS, KINDS, TrialMetadata
from .windows import Window

__all__ = ["SilGains", "MatchingSpec", "Trial", "Experiment", "load_experiment", "load_windows"]


@dataclass(frozen=True)
class SilGains:
    """Steer-into-lean controller: ``T = k_low (v_avg - v) phidot`` below ``v_avg`` (m/s),
    ``T = k_high (v - v_avg) phi`` above."""

    v_avg: float
    k_low: float
    k_high: float


@dataclass(frozen=True)
class MatchingSpec:
    """Model-matching design: changed parameters, the dependent set and where it is solved.

    ``solve_at`` is ``"each_speed"``, ``"all_speeds"`` or a speed in m/s.
    """

    changed: Mapping[str, float]
    dependent: tuple[str, ...]
    solve_at: str | float


@dataclass(frozen=True)
class Trial:
    """One recording of the experiment."""

    file: Path
    kind: str
    controller: str
    speed_mps: float
    frequency_hz: float | None = None

    @property
    def metadata(self) -> TrialMetadata:
        """The trial's metadata as attached to its recording."""
        return TrialMetadata(kind=self.kind, controller=self.controller, speed_mps=self.speed_mps,
                             frequency_hz=self.frequency_hz, source="manifest")


@dataclass(frozen=True)
class Experiment:
    """A parsed manifest. ``windows`` maps a trial file to its hand-picked windows, or is None."""

    path: Path
    plant: ParameterSet
    sil: SilGains
    matching: MatchingSpec | None
    sample_rate_hz: float
    trials: tuple[Trial, ...]
    windows: Mapping[Path, tuple[Window, ...]] | None = field(default=None)


def _require(doc: Mapping[str, Any], key: str, where: str) -> Any:
    if key not in doc:
        raise ManifestError(f"{where}{key}", "is missing")
    return doc[key]


def _positive(value: Any, where: str, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or value < 0 or (value == 0 and not allow_zero):
        raise ManifestError(where, f"must be a {'non-negative' if allow_zero else 'positive'} number, got {value!r}")
    return float(value)


def _object(value: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ManifestError(where, "must be a JSON object")
    return value


def _read_json(path: Path) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ManifestError(str(path), f"cannot be read: {exc.strerror or exc}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ManifestError(f"{path}: line {exc.lineno} column {exc.colno}", f"is not valid JSON: {exc.msg}") from None


def load_windows(path: str | os.PathLike[str]) -> dict[Path, tuple[Window, ...]]:
    """Read an ``analysis-windows.json`` file; trial paths are resolved against its folder.

    Returns
    -------
    dict
        Absolute trial path -> windows (``source="manifest"``), in file order.
    """
    path = Path(path)
    doc = _object(_read_json(path), str(path))
    out: dict[Path, list[Window]] = {}
    for key, kind in (("impulse_windows", "impulse"), ("sine_windows", "sine")):
        items = doc.get(key, [])
        if not isinstance(items, list):
            raise ManifestError(f"{path}: {key}", "must be a list")
        for i, item in enumerate(items):
            where = f"{path}: {key}[{i}]."
            item = _object(item, where[:-1])
            file = _require(item, "file", where)
            if not isinstance(file, str):
                raise ManifestError(where + "file", "must be a path string")
            start, stop = _require(item, "start", where), _require(item, "stop", where)
            for name, value in (("start", start), ("stop", stop)):
                if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                    raise ManifestError(where + name, f"must be a non-negative integer row, got {value!r}")
            if stop <= start:
                raise ManifestError(where + "stop", f"must be after start ({start}), got {stop}")
            out.setdefault((path.parent / file).resolve(), []).append(
                Window(start=start, stop=stop, kind=kind, source="manifest"))
    return {k: tuple(v) for k, v in out.items()}


def load_experiment(path: str | os.PathLike[str]) -> Experiment:
    """Load and validate an experiment manifest.

    Raises
    ------
    ManifestError
        Naming the manifest and the field at fault (plant errors name the plant field).
    """
    path = Path(path).resolve()
    base = path.parent
    doc = _object(_read_json(path), str(path))
    pre = f"{path.name}: "
    known = {"plant", "controller", "sample_rate_hz", "windows", "trials", "name", "notes"}
    for key in doc:
        if key not in known:
            raise ManifestError(pre + key, f"is not a manifest key (keys: {', '.join(sorted(known))})")
    raw_plant = _require(doc, "plant", pre)
    try:
        if isinstance(raw_plant, str):
            plant = load_parameter_set(base / raw_plant)
        else:
            plant = parameter_set_from_dict(_object(raw_plant, pre + "plant"), default_name="plant")
    except ParameterError as exc:
        raise ManifestError(pre + "plant", str(exc)) from None
    ctrl = _object(_require(doc, "controller", pre), pre + "controller")
    sil_doc = _object(_require(ctrl, "sil", pre + "controller."), pre + "controller.sil")
    sil = SilGains(*(_positive(_require(sil_doc, k, pre + "controller.sil."), pre + f"controller.sil.{k}", allow_zero=True)
                     for k in ("v_avg", "k_low", "k_high")))
    matching = None
    if "matching" in ctrl and ctrl["matching"] is not None:
        where = pre + "controller.matching."
        mdoc = _object(ctrl["matching"], where[:-1])
        changed = _object(_require(mdoc, "changed", where), where + "changed")
        for k, v in changed.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ManifestError(f"{where}changed.{k}", f"must be a number, got {v!r}")
        dependent = _require(mdoc, "dependent", where)
        if not isinstance(dependent, list) or not all(isinstance(d, str) for d in dependent):
            raise ManifestError(where + "dependent", "must be a list of parameter names")
        solve_at = mdoc.get("solve_at", "each_speed")
        if not (solve_at in ("each_speed", "all_speeds") or
                (isinstance(solve_at, (int, float)) and not isinstance(solve_at, bool) and solve_at > 0)):
            raise ManifestError(where + "solve_at", f"must be 'each_speed', 'all_speeds' or a speed in m/s, got {solve_at!r}")
        matching = MatchingSpec(changed=MappingProxyType({k: float(v) for k, v in changed.items()}),
                                dependent=tuple(dependent),
                                solve_at=float(solve_at) if not isinstance(solve_at, str) else solve_at)
    rate = _positive(doc.get("sample_rate_hz", 100.0), pre + "sample_rate_hz")
    raw_trials = _require(doc, "trials", pre)
    if not isinstance(raw_trials, list) or not raw_trials:
        raise ManifestError(pre + "trials", "must be a non-empty list")
    trials = []
    for i, item in enumerate(raw_trials):
        where = pre + f"trials[{i}]."
        item = _object(item, where[:-1])
        file = _require(item, "file", where)
        if not isinstance(file, str) or not file:
            raise ManifestError(where + "file", "must be a path string")
        kind = _require(item, "kind", where)
        if kind not in KINDS:
            raise ManifestError(where + "kind", f"must be one of {', '.join(KINDS)}, got {kind!r}")
        controller = _require(item, "controller", where)
        if controller not in CONTROLLERS:
            raise ManifestError(where + "controller", f"must be one of {', '.join(CONTROLLERS)}, got {controller!r}")
        speed = _positive(_require(item, "speed_mps", where), where + "speed_mps")
        freq = item.get("frequency_hz")
        if kind == "sine":
            freq = _positive(_require(item, "frequency_hz", where), where + "frequency_hz")
        elif freq is not None:
            freq = _positive(freq, where + "frequency_hz")
        trials.append(Trial(file=(base / file).resolve(), kind=kind, controller=controller, speed_mps=speed,
                            frequency_hz=freq))
    windows = None
    if doc.get("windows"):
        if not isinstance(doc["windows"], str):
            raise ManifestError(pre + "windows", "must be a path to an analysis-windows file")
        windows = MappingProxyType(load_windows(base / doc["windows"]))
    return Experiment(path=path, plant=plant, sil=sil, matching=matching, sample_rate_hz=rate,
                      trials=tuple(trials), windows=windows)
