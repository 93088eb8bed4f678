"""What an experiment measured, as flat observations with their trial-to-trial scatter.

An observation is one identified value of one window: a weave eigenvalue of an impulse window, a
pair of Bode gains of a sine window, and for every window the speed the bike logged (its wheel
sensor) against the treadmill speed of the manifest. Scatter is estimated from the data
themselves (pooled within-condition spread for weave and speed, the spread about a smooth curve
for Bode gains), so residuals can be standardised without trusting any model.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from refbike.trials.analysis import ExperimentAnalysis, analyse_experiment
from refbike.trials.manifest import Experiment
from refbike.trials.reader import read_recording

__all__ = ["WeaveObservation", "BodeObservation", "Observations", "collect_observations", "wrap_deg"]

#: a sine window whose output is less sinusoidal than this (share of variance) is not a Bode point
MIN_COHERENCE = 0.5
#: lower limits of the scatter (rad/s, rad/s, dB, deg, m/s): no observation is trusted beyond these. The
#: phase floor is the gain floor in the same relative units (1 dB of gain ~ 6.6 deg of phase for a
#: phasor error of a given size), so gains and phases weigh alike when both sit on their floors
SCATTER_FLOOR = {"sigma": 0.1, "omega": 0.1, "bode_db": 0.25, "bode_deg": 0.25 * 180 / (20 * np.pi / np.log(10)),
                 "speed": 0.01}


@dataclass(frozen=True)
class WeaveObservation:
    """One identified weave eigenvalue."""

    controller: str
    speed: float
    sigma: float
    omega: float
    window_rows: int
    fork_rate_amplitude: float
    file: str
    #: measured [phi, delta, phidot, deltadot] at the window's first row, and the fork command before it
    start_state: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    previous_command: float = 0.0
    #: the measured lean rate over the window, rad/s (what the estimator fitted)
    lean_rate: tuple[float, ...] = ()


@dataclass(frozen=True)
class BodeObservation:
    """Gains (dB; lean rate re 1 rad/s/N m, fork angle re 1 rad/N m) and phases (deg, output
    relative to the measured hand torque) of one sine window."""

    controller: str
    speed: float
    frequency_hz: float
    lean_rate_db: float
    fork_angle_db: float
    fork_rate_amplitude: float
    file: str
    #: standard errors of the two gains from the sine fit, dB
    gain_db_std: float = float("nan")
    #: the window's rows, and the measured hand torque from the recording's first row to the
    #: window's end (N m): the model is driven with it to predict the window like for like
    window: tuple[int, int] = (0, 0)
    hand_torque: tuple[float, ...] = ()
    #: phases of the lean rate and the fork angle relative to the hand torque, deg (NaN: not measured)
    lean_rate_deg: float = float("nan")
    fork_angle_deg: float = float("nan")


@dataclass(frozen=True)
class Observations:
    """Everything the diagnosis compares against.

    Attributes
    ----------
    weave, bode : tuple
    speed_true, speed_logged : ndarray
        Per window: manifest (treadmill) speed and mean logged sensor speed, m/s.
    scatter : dict of str to float
        ``sigma``, ``omega`` (rad/s), ``bode_db`` (dB), ``bode_deg`` (deg), ``speed`` (m/s).
    impulse_window_rows : int
        Typical impulse window length (rows), for like-for-like predictions.
    """

    weave: tuple[WeaveObservation, ...]
    bode: tuple[BodeObservation, ...]
    speed_true: NDArray[np.float64]
    speed_logged: NDArray[np.float64]
    scatter: dict[str, float]
    impulse_window_rows: int = 100
    rejected: int = 0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def phase_scatter(self) -> float:
        """Trial-to-trial scatter of the Bode phases, deg (the floor when not estimated)."""
        return float(self.scatter.get("bode_deg", SCATTER_FLOOR["bode_deg"]))

    def controllers(self) -> list[str]:
        return sorted({o.controller for o in self.weave} | {o.controller for o in self.bode})

    @cached_property
    def values(self) -> dict[str, NDArray[np.float64]]:
        """The measured values as arrays (a fit compares them with every prediction): ``sigma``,
        ``omega`` per weave window, ``lean_rate_db``, ``fork_angle_db``, ``lean_rate_deg``,
        ``fork_angle_deg`` per Bode window."""
        w, b = self.weave, self.bode
        return {"sigma": np.array([o.sigma for o in w], dtype=float), "omega": np.array([o.omega for o in w], dtype=float),
                "lean_rate_db": np.array([o.lean_rate_db for o in b], dtype=float),
                "fork_angle_db": np.array([o.fork_angle_db for o in b], dtype=float),
                "lean_rate_deg": np.array([o.lean_rate_deg for o in b], dtype=float),
                "fork_angle_deg": np.array([o.fork_angle_deg for o in b], dtype=float)}


def _pooled_std(groups: dict[Any, list[float]]) -> float:
    """Pooled within-group standard deviation (NaN when no group has two values)."""
    ss, dof = 0.0, 0
    for values in groups.values():
        if len(values) >= 2:
            a = np.asarray(values)
            ss += float(np.sum((a - a.mean()) ** 2))
            dof += a.size - 1
    return float(np.sqrt(ss / dof)) if dof else float("nan")


def wrap_deg(x: Any) -> Any:
    """Angles wrapped to [-180, 180) deg."""
    return (np.asarray(x, dtype=float) + 180.0) % 360.0 - 180.0


def _bode_scatter(bode: tuple[BodeObservation, ...], phase: bool = False) -> float:
    """Trial-to-trial spread of Bode gains (dB) or, with ``phase``, phases (deg).

    Windows of the same file are repeated measurements at one frequency: their robust pooled
    spread is used when there are any; otherwise the sine fits' own standard errors (a phasor
    error of relative size e moves the gain by 8.69 e dB and the phase by 57.3 e deg).
    """
    groups: dict[Any, list[float]] = {}
    for o in bode:
        values = (o.lean_rate_deg, o.fork_angle_deg) if phase else (o.lean_rate_db, o.fork_angle_db)
        for output, value in zip(("lean", "fork"), values):
            if np.isfinite(value):
                groups.setdefault((o.file, output), []).append(float(value))
    if phase:  # about each file's first window, so a spread across +-180 deg is not 360
        groups = {k: [v[0] + float(wrap_deg(x - v[0])) for x in v] for k, v in groups.items()}
    # robust pooling: one transient window in a file must not inflate everyone's scatter
    devs = [d for v in groups.values() if len(v) >= 2
            for d in (np.asarray(v) - np.median(v)) * np.sqrt(len(v) / (len(v) - 1))]
    if len(devs) >= 4:
        return float(1.4826 * np.median(np.abs(devs)))
    # no repeated windows: the sine fits' own standard errors (RMS), i.e. the measurement noise
    stds = np.array([o.gain_db_std for o in bode]) * (180 / np.pi / (20 / np.log(10)) if phase else 1.0)
    stds = stds[np.isfinite(stds)]
    return float(np.sqrt(np.mean(stds**2))) if stds.size else float("nan")


def _amplitude(x: NDArray[np.float64]) -> float:
    """Peak amplitude of a roughly sinusoidal signal from its RMS about the mean."""
    return float(np.sqrt(2.0) * np.std(x)) if x.size else float("nan")


def collect_observations(experiment: Experiment, analysis: ExperimentAnalysis | None = None) -> Observations:
    """Turn an analysed experiment into observations.

    Parameters
    ----------
    experiment : Experiment
    analysis : ExperimentAnalysis, optional
        The trials' analysis (default: :func:`refbike.trials.analysis.analyse_experiment`).
    """
    analysis = analysis or analyse_experiment(experiment)
    weave: list[WeaveObservation] = []
    bode: list[BodeObservation] = []
    v_true: list[float] = []
    v_logged: list[float] = []
    rows: list[int] = []
    rejected = 0
    for trial, result in zip(experiment.trials, analysis.trials):
        rec = read_recording(trial.file, metadata=trial.metadata, sample_rate_hz=experiment.sample_rate_hz)
        ctl = trial.controller or "sil"
        for window, entry in zip(result.windows, result.weave or result.bode):
            seg = slice(window.start, window.stop)
            v_true.append(float(trial.speed_mps))
            v_logged.append(float(np.mean(rec["speed"][seg])))
            # steer-rate amplitude from the (smooth) fork angle times the oscillation frequency: the
            # logged fork rate is a backward difference whose noise would inflate it
            omega = float(entry["omega"]) if result.kind == "impulse" else 2 * np.pi * float(entry["frequency_hz"])
            amp = _amplitude(rec["fork_angle"][seg]) * abs(omega) if np.isfinite(omega) else float("nan")
            if result.kind == "impulse":
                if not entry.get("accepted", True):
                    rejected += 1
                    continue
                k = window.start
                state = tuple(float(rec[c][k]) for c in ("lean_angle", "fork_angle", "lean_rate", "fork_rate"))
                previous = float(rec["command_fork"][k - 1]) if k > 0 else 0.0
                weave.append(WeaveObservation(ctl, float(trial.speed_mps), float(entry["sigma"]), float(entry["omega"]),
                                              window.stop - window.start, amp, result.file, state, previous,
                                              tuple(float(x) for x in rec["lean_rate"][seg])))
                rows.append(window.stop - window.start)
            else:
                coherence = min(entry.get("coherence", {}).values() or [1.0])
                if not (np.isfinite(entry["lean_rate_db"]) and np.isfinite(entry["fork_angle_db"])) \
                        or coherence < MIN_COHERENCE:
                    rejected += 1
                    continue
                std = float(np.hypot(entry.get("lean_rate_db_std", np.nan), entry.get("fork_angle_db_std", np.nan)) / np.sqrt(2))
                bode.append(BodeObservation(ctl, float(trial.speed_mps), float(entry["frequency_hz"]),
                                            float(entry["lean_rate_db"]), float(entry["fork_angle_db"]), amp,
                                            result.file, std, (window.start, window.stop),
                                            tuple(float(x) for x in rec["hand_torque"][:window.stop]),
                                            float(entry.get("lean_rate_phase_deg", np.nan)),
                                            float(entry.get("fork_angle_phase_deg", np.nan))))
    groups_s: dict[Any, list[float]] = {}
    groups_w: dict[Any, list[float]] = {}
    for o in weave:
        groups_s.setdefault((o.controller, o.speed), []).append(o.sigma)
        groups_w.setdefault((o.controller, o.speed), []).append(o.omega)
    vt, vl = np.array(v_true), np.array(v_logged)
    speed_groups: dict[Any, list[float]] = {}
    for a, b in zip(vt, vl):
        speed_groups.setdefault(a, []).append(b)
    raw = {"sigma": _pooled_std(groups_s), "omega": _pooled_std(groups_w), "bode_db": _bode_scatter(tuple(bode)),
           "bode_deg": _bode_scatter(tuple(bode), phase=True), "speed": _pooled_std(speed_groups)}
    scatter = {k: float(max(v, SCATTER_FLOOR[k])) if np.isfinite(v) else SCATTER_FLOOR[k] * 4 for k, v in raw.items()}
    return Observations(tuple(weave), tuple(bode), vt, vl, scatter,
                        int(np.median(rows)) if rows else 100, rejected, {"raw_scatter": raw})
