"""Analyse an experiment: per trial, windows -> weave fits (impulse) or Bode points (sine).

Results are plain dataclasses with ``as_dict()`` giving the contract's JSON shape
(``refbike analyze``): per trial ``file``, ``kind``, ``controller``, ``speed_mps`` and ``weave`` or
``bode`` lists.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .frequency_response import fft_response, identify_frequency, sine_fit_response
from .manifest import Experiment
from .reader import read_recording
from .recording import Recording
from .segmentation import segment_recording
from .weave_fit import fit_weave
from .windows import Window

__all__ = ["TrialAnalysis", "ExperimentAnalysis", "analyse_recording", "analyse_experiment", "WINDOW_MODES"]

WINDOW_MODES = ("default", "auto", "manifest")


@dataclass(frozen=True)
class TrialAnalysis:
    """Everything found in one trial."""

    file: str
    kind: str
    controller: str | None
    speed_mps: float | None
    windows: tuple[Window, ...]
    weave: tuple[dict[str, Any], ...] = ()
    bode: tuple[dict[str, Any], ...] = ()
    frequency_hz: float | None = None

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"file": self.file, "kind": self.kind, "controller": self.controller,
                               "speed_mps": self.speed_mps}
        if self.kind == "impulse":
            out["weave"] = list(self.weave)
        else:
            out["frequency_hz"] = self.frequency_hz
            out["bode"] = list(self.bode)
        return out


@dataclass(frozen=True)
class ExperimentAnalysis:
    """All trials of an experiment."""

    trials: tuple[TrialAnalysis, ...]
    method: str
    windows: str
    extra: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"trials": [t.as_dict() for t in self.trials], "method": self.method, "windows": self.windows}


def _weave_entry(rec: Recording, w: Window, method: str) -> dict[str, Any]:
    q = rec["lean_rate"][w.start:w.stop]
    fit = fit_weave(np.arange(q.size) / rec.sample_rate_hz, q, method=method)
    entry = {"sigma": fit.sigma, "omega": fit.omega, "window": [w.start, w.stop]}
    entry.update({k: v for k, v in fit.as_dict().items() if k not in ("sigma", "omega")})
    entry["window_source"] = w.source
    entry["window_quality"] = w.quality
    return entry


def _bode_entry(rec: Recording, w: Window, nominal_hz: float | None, method: str) -> dict[str, Any]:
    s = slice(w.start, w.stop)
    t, u = rec.time()[s], rec["hand_torque"][s]
    if method == "thesis":
        lean, fork = fft_response(u, rec["lean_rate"][s], rec.sample_rate_hz), fft_response(u, rec["fork_angle"][s], rec.sample_rate_hz)
        f = lean.frequency_hz
    else:
        f = identify_frequency(t, u, nominal_hz)
        lean, fork = sine_fit_response(t, u, rec["lean_rate"][s], f), sine_fit_response(t, u, rec["fork_angle"][s], f)
    return {"frequency_hz": f, "lean_rate_db": lean.gain_db, "fork_angle_db": fork.gain_db, "window": [w.start, w.stop],
            "lean_rate_db_std": lean.gain_db_std, "fork_angle_db_std": fork.gain_db_std,
            "lean_rate_phase_deg": lean.phase_deg, "fork_angle_phase_deg": fork.phase_deg,
            "lean_rate_phase_deg_std": lean.phase_deg_std, "fork_angle_phase_deg_std": fork.phase_deg_std,
            "coherence": {"lean_rate": lean.coherence, "fork_angle": fork.coherence}, "method": lean.method,
            "window_source": w.source, "window_quality": w.quality}


def analyse_recording(rec: Recording, windows: Sequence[Window] | None = None, *, method: str = "default",
                      file: str = "") -> TrialAnalysis:
    """Analyse one recording; ``windows=None`` segments it automatically (manual windows win)."""
    md = rec.metadata
    if md.kind not in ("impulse", "sine"):
        raise ValueError(f"{file or rec.name}: trial kind unknown; give it in the manifest or the upload form")
    wins = tuple(windows) if windows is not None else tuple(segment_recording(rec))
    for w in wins:
        if w.stop > rec.n_rows:
            raise ValueError(f"{file or rec.name}: window {w.start}..{w.stop} ends after the last row ({rec.n_rows})")
    if md.kind == "impulse":
        weave = tuple(_weave_entry(rec, w, method) for w in wins)
        return TrialAnalysis(file or rec.name, "impulse", md.controller, md.speed_mps, wins, weave=weave)
    bode = tuple(_bode_entry(rec, w, md.frequency_hz, method) for w in wins)
    return TrialAnalysis(file or rec.name, "sine", md.controller, md.speed_mps, wins, bode=bode,
                         frequency_hz=md.frequency_hz)


def analyse_experiment(experiment: Experiment, *, windows: str = "default", method: str = "default",
                       overrides: dict[Path, Sequence[Window]] | None = None) -> ExperimentAnalysis:
    """Analyse every trial of ``experiment``.

    Parameters
    ----------
    windows : {"default", "auto", "manifest"}
        ``default``: the manifest's windows where it has them, else automatic segmentation.
    method : {"default", "thesis"}
    overrides : dict, optional
        Trial file -> windows a person set; they replace any other windows of that trial.
    """
    if windows not in WINDOW_MODES:
        raise ValueError(f"windows: must be one of {WINDOW_MODES}, got {windows!r}")
    if windows == "manifest" and experiment.windows is None:
        raise ValueError(f"{experiment.path.name}: windows: the manifest names no analysis-windows file")
    results = []
    base = experiment.path.parent
    for trial in experiment.trials:
        rec = read_recording(trial.file, metadata=trial.metadata, sample_rate_hz=experiment.sample_rate_hz)
        chosen: Sequence[Window] | None = None
        if overrides and trial.file in overrides:
            chosen = overrides[trial.file]
        elif windows != "auto" and experiment.windows is not None:
            chosen = experiment.windows.get(trial.file, () if windows == "manifest" else None)
        try:
            rel = str(trial.file.relative_to(base))
        except ValueError:
            rel = str(trial.file)
        results.append(analyse_recording(rec, chosen, method=method, file=rel))
    return ExperimentAnalysis(tuple(results), method=method, windows=windows)
