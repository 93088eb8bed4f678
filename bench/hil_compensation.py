"""Hardware in the loop, simulated: record, diagnose, compensate, push, record again.

One *case* is a simulated bike (``python -m device_bridge.simbike --effects ...``, run faster than
real time) with effects concealed in it. Through the bridge (HELLO, push, SET_CONTROLLER,
PERTURB, TELEMETRY recorded as Teensy logs) the plain model-matching table is pushed and the
thesis protocol recorded (impulse trials with matching off and on, sine trials at 4 m/s); the
recordings are diagnosed (``refbike.diagnosis``) knowing nothing of the effects, the
compensated table is designed from the diagnosis and pushed, and the impulse trials with
matching on are recorded again. The measured weave eigenvalue (the mean of the recordings' own
accepted one-second weave fits) is compared per speed with reference + SIL; the plain table's can
be recorded again after the diagnosis with more pushes per speed, like the compensated one, so
that both means rest on enough fits to tell a real miss from the fits' scatter.

Used by ``bench/bench_compensation.py`` and by a slow test.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from device_bridge.messages import Ack, ControllerMode, Perturb, PerturbationKind, SimSetSpeed
from device_bridge.push import push_table, set_controller
from device_bridge.simbike.bicycle import default_plant_path
from device_bridge.simbike.testing import running_simbike
from device_bridge.table import DeviceImage as DeviceTable
from device_bridge.telemetry import FramedTelemetryRecorder
from device_bridge.transport import SerialTransport
from refbike.diagnosis.compensate import design_compensation, diagnosed_model
from refbike.diagnosis.report import diagnose
from refbike.diagnosis.synthetic import THESIS_MATCHING
from refbike.dynamics.closed_loop import reference_loop
from refbike.dynamics.controllers import THESIS_SIL, ModelMatching
from refbike.dynamics.matching import solve_reference
from refbike.dynamics.modes import eigen_sweep
from refbike.dynamics.parameters import load_parameter_set
from refbike.trials.analysis import analyse_experiment
from refbike.trials.filenames import trial_file_name
from refbike.trials.manifest import load_experiment

#: the bike's loop rate on the wall clock (100: real time); the host must keep up with its
#: telemetry (a dropped frame is a gap in the log, refused below), so only a few times real time
LOOP_HZ = 300.0
IMPULSE_SPEEDS = (2.0, 3.0, 4.0, 5.0)
SINE_FREQUENCIES = (1.0, 1.5, 2.0, 2.5, 3.0)
#: a lateral push: 40 N m lean torque for 0.15 s (a lean-rate kick of about 0.45 rad/s on the thesis bike)
PUSH = (40.0, 0.15)
#: pushes per impulse trial of the diagnosed recordings (alternating in sign), the first FIRST_PUSH s
#: into the trial, one every PUSH_SPACING s; a trial ends a spacing after its last push
PUSHES = 3
FIRST_PUSH = 1.0
PUSH_SPACING = 4.0
#: spacing of the pushes of the measured recordings, s. 4 s is the segmentation's refractory time
#: (``_REFRACTORY_S``, from a window's start, which comes 0.2 s after its push): at 4 s the next push
#: fell inside it about every other time, and at 5 m/s the last push still rang when the next came
#: (its window scored unsettled), so a trial of six pushes gave 1-5 windows; 6 s apart gave 5-6
MEASURE_SPACING = 6.0
SENSOR_NOISE = 0.002


def thesis_design() -> ModelMatching:
    plant = load_parameter_set(default_plant_path())
    ref = solve_reference(plant, dict(THESIS_MATCHING["changed"]), list(THESIS_MATCHING["dependent"]), THESIS_MATCHING["solve_at"])
    return ModelMatching(plant, ref, THESIS_SIL)


def plain_table(design: ModelMatching) -> DeviceTable:
    speeds = np.arange(1.0, 8.0 + 1e-9, 0.25)
    F, G = design.gains(speeds)
    return DeviceTable(speeds, F, G)


def reference_weave(design: ModelMatching, speeds: Sequence[float]) -> dict[float, complex]:
    grid = np.unique(np.concatenate([np.linspace(0.5, 8.0, 76), np.asarray(speeds, dtype=float)]))
    sweep = eigen_sweep(reference_loop(design.reference, design.sil), grid, critical_speeds=False)
    return {float(v): complex(sweep.modes["weave"][int(np.argmin(np.abs(grid - v)))]) for v in speeds}


class TelemetryGap(RuntimeError):
    """The host lost telemetry frames: the log would not be one row per loop."""


class Rig:
    """The bench around one running simulated bike: records trials into a folder."""

    def __init__(self, transport: SerialTransport, folder: Path) -> None:
        self.transport = transport
        self.folder = folder
        self.trials: list[dict[str, Any]] = []
        # the simulator runs the nominal parameters exactly: its manifests' plant states no uncertainty (see manifest)
        plant = json.loads(default_plant_path().read_text())
        plant.pop("uncertainty", None)
        self.plant_path = folder / "plant-exact.json"
        self.plant_path.write_text(json.dumps(plant, indent=1))

    def _record(self, rel: str, speed: float, mode: ControllerMode, events: Sequence[tuple[float, Any]], length: float) -> None:
        """Record ``length`` s (simulated) and send each event's message at its time (by the log's rows)."""
        self.transport.request(SimSetSpeed(speed), Ack)
        set_controller(self.transport, mode)
        path = self.folder / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        recorder = FramedTelemetryRecorder(self.transport)
        recorder.start(path)
        try:
            for t, message in list(events) + [(length, None)]:
                while recorder.rows < int(round(t * 100)):
                    if recorder.error is not None:
                        raise recorder.error
                    time.sleep(0.002)
                if message is not None:
                    self.transport.request(message, Ack)
        finally:
            recorder.stop()
        if recorder.gaps:
            raise TelemetryGap(f"{rel}: {recorder.gaps} telemetry frames lost; lower LOOP_HZ")

    def impulse(self, speed: float, table_on: bool, subfolder: str = "impulse", pushes: int = PUSHES,
                spacing: float = PUSH_SPACING) -> None:
        """One impulse trial at ``speed`` (m/s) with ``pushes`` lateral pushes (:data:`PUSH`) ``spacing`` s apart."""
        if pushes < 1:
            raise ValueError(f"pushes: need at least one push per trial, got {pushes}")
        controller = "mm" if table_on else "sil"
        rel = f"{subfolder}/{trial_file_name('impulse', controller, speed)}"
        settle = 3.0  # the previous trial's motion dies out inside the recording's first seconds
        events = [(settle + FIRST_PUSH + k * spacing,
                   Perturb(PerturbationKind.IMPULSE, (1.0 if k % 2 == 0 else -1.0) * PUSH[0], 0.0, PUSH[1]))
                  for k in range(pushes)]
        length = settle + FIRST_PUSH + pushes * spacing
        self._record(rel, speed, ControllerMode.TABLE if table_on else ControllerMode.SIL, events, length)
        self.trials.append({"file": rel, "kind": "impulse", "controller": controller, "speed_mps": float(speed)})

    def sine(self, speed: float, frequency: float, table_on: bool) -> None:
        controller = "mm" if table_on else "sil"
        rel = f"sine-{speed:g}mps/{trial_file_name('sine', controller, speed, frequency)}"
        duration = 3.0 + 10.0 / frequency
        events = [(1.0, Perturb(PerturbationKind.SINE, 1.0, frequency, duration))]
        self._record(rel, speed, ControllerMode.TABLE if table_on else ControllerMode.SIL, events, duration + 1.2)
        self.trials.append({"file": rel, "kind": "sine", "controller": controller, "speed_mps": float(speed),
                            "frequency_hz": float(frequency)})

    def manifest(self, name: str, trials: Sequence[dict[str, Any]]) -> Path:
        """The experiment manifest of ``trials``, against the simulated bike's plant as exactly known.

        The simulator runs the nominal parameters exactly, so the manifest's plant carries no
        stated uncertainty: with the thesis bicycle's Table 3-1 ranges (IHzz 0-0.1 kg m^2, IBxz
        -0.5-1.8 kg m^2) a concealed motor gain of 0.8 is as well explained by inertias within
        those ranges, and the diagnosis rightly says so (issue 19); this loop tests compensation.
        """
        doc = {"name": name, "plant": str(self.plant_path),
               "controller": {"sil": {"v_avg": THESIS_SIL.v_avg, "k_low": THESIS_SIL.k_low, "k_high": THESIS_SIL.k_high},
                              "matching": {k: (dict(v) if isinstance(v, dict) else v) for k, v in THESIS_MATCHING.items()}},
               "sample_rate_hz": 100, "trials": list(trials)}
        doc["controller"]["matching"]["dependent"] = list(THESIS_MATCHING["dependent"])
        path = self.folder / f"{name}.json"
        path.write_text(json.dumps(doc, indent=1))
        return path


def measured_fits(manifest: Path) -> tuple[dict[float, list[complex]], dict[float, int]]:
    """The accepted weave fits per speed of the manifest's impulse trials (1/s), and how many
    windows were fitted at each speed (accepted or not)."""
    analysis = analyse_experiment(load_experiment(manifest))
    out: dict[float, list[complex]] = {}
    windows: dict[float, int] = {}
    for trial in analysis.trials:
        if trial.kind != "impulse":
            continue
        v = float(trial.speed_mps)
        windows[v] = windows.get(v, 0) + len(trial.weave)
        for w in trial.weave:
            if w.get("accepted", True) and w.get("sigma") is not None and np.isfinite(w["sigma"]):
                out.setdefault(v, []).append(complex(w["sigma"], w["omega"]))
    return out, windows


def measured_weave(manifest: Path) -> dict[float, complex]:
    """Mean accepted weave fit per speed of the manifest's impulse trials, 1/s."""
    return {v: complex(np.mean(z)) for v, z in measured_fits(manifest)[0].items()}


def debiased_fits(manifest: Path, design: ModelMatching, controller: Any, model: Any,
                  compensation: Any = None) -> dict[float, list[complex]]:
    """The accepted weave fits per speed with the weave estimator's own bias removed, 1/s.

    A 1 s fit of a lean-rate record is not the eigenvalue: other modes ring in the window and
    the window is short. As in the diagnosis (like for like), the loop (``controller`` on the bike
    described by ``model``) is run from each window's logged start through the same estimator,
    and that fit's offset from the loop's eigenvalue is taken off the measurement. With a
    ``compensation`` whose tanh term cancels part of the model's Coulomb friction, the loop of
    each speed carries what is left of it at that speed's mean steer-rate amplitude (as a
    Coulomb friction of the same describing function there), not the whole friction.
    """
    from refbike.diagnosis.compensate import residual_coulomb
    from refbike.diagnosis.observations import collect_observations
    from refbike.diagnosis.predict import Setting, estimator_bias

    obs = collect_observations(load_experiment(manifest))
    setting = Setting(design.plant, {"mm": controller}, 100.0)
    speeds = sorted({float(o.speed) for o in obs.weave})
    if compensation is None or not getattr(compensation, "coulomb_tau", 0.0) or not model.coulomb:
        models = {v: model for v in speeds}
    else:
        models = {}
        for v in speeds:
            amp = float(np.mean([o.fork_rate_amplitude for o in obs.weave if float(o.speed) == v]))
            models[v] = replace(model, coulomb=residual_coulomb(model, compensation, amp))
    distinct = {id(m): m for m in models.values()}  # one model for every speed without a tanh term: one bias
    biases = {key: estimator_bias(setting, m, obs)[: len(obs.weave)] for key, m in distinct.items()}
    out: dict[float, list[complex]] = {}
    for k, o in enumerate(obs.weave):
        b = biases[id(models[float(o.speed)])][k]
        out.setdefault(float(o.speed), []).append(complex(o.sigma - b.real, o.omega - b.imag))
    return out


def scatter(fits: Sequence[complex], reference: complex) -> tuple[int, float, float]:
    """Number of fits, their standard deviation and the standard error of their mean, both
    relative to ``|reference|`` (the sample standard deviation of the complex fits: the root mean
    square distance from their mean with n - 1; NaN with fewer than two fits)."""
    z = np.asarray(fits, dtype=complex)
    n = int(z.size)
    if n < 2:
        return n, float("nan"), float("nan")
    sd = float(np.sqrt(np.sum(np.abs(z - z.mean()) ** 2) / (n - 1)) / abs(reference))
    return n, sd, sd / math.sqrt(n)


@dataclass
class CaseResult:
    """One case's measured weave per speed (1/s): the accepted fits, raw and debiased, with the
    plain and the compensated table; ``windows`` the fitted windows per speed (accepted or not)
    and ``pushes`` the pushes per speed of the measured recordings."""

    effects: str
    diagnosed: str
    speeds: list[float]
    reference: dict[float, complex]
    fits: dict[str, dict[float, list[complex]]]
    windows: dict[str, dict[float, int]]
    pushes: int
    compensation: dict[str, Any]
    safety_passed: bool
    pushed: bool
    seconds: float
    notes: list[str] = field(default_factory=list)

    def mean(self, which: str) -> dict[float, complex]:
        """Mean fit per speed of ``which`` ("plain", "compensated", "plain_debiased", "compensated_debiased"), 1/s."""
        return {v: complex(np.mean(z)) for v, z in self.fits[which].items() if len(z)}

    @property
    def plain(self) -> dict[float, complex]:
        return self.mean("plain")

    @property
    def compensated(self) -> dict[float, complex]:
        return self.mean("compensated")

    def error(self, which: str) -> dict[float, float]:
        got = self.mean(which)
        return {v: abs(got[v] - self.reference[v]) / abs(self.reference[v]) if v in got else float("nan") for v in self.speeds}

    def scatter(self, which: str) -> dict[float, tuple[int, float, float]]:
        """Per speed: accepted fits, their standard deviation and the standard error of their mean (relative to the reference)."""
        return {v: scatter(self.fits[which].get(v, []), self.reference[v]) for v in self.speeds}

    def passes(self, which: str = "_debiased") -> bool:
        """Within 5 % of reference + SIL at every speed, or the error down by 80 % (the looser);
        ``which`` "" judges the raw fits, "_debiased" the fits with the estimator's bias removed."""
        plain, comp = self.error("plain" + which), self.error("compensated" + which)
        return all(comp[v] <= max(0.05, 0.2 * plain[v]) for v in self.speeds)


def run_case(effects: str, folder: Path, *, impulse_speeds: Sequence[float] = IMPULSE_SPEEDS,
             sine_frequencies: Sequence[float] = SINE_FREQUENCIES, seed: int = 0, loop_hz: float = LOOP_HZ,
             pushes: int | None = None, measure_pushes: int | None = None) -> CaseResult:
    """One case of the module docstring; ``effects`` in the simulated bike's ``--effects`` form;
    ``loop_hz`` the bike's loop rate on the wall clock (lower it on a busy machine).

    ``pushes``: pushes per impulse trial of the recordings diagnosed, :data:`MEASURE_SPACING`
    apart; None: :data:`PUSHES`, :data:`PUSH_SPACING` apart (the protocol the diagnosis was
    developed on). ``measure_pushes``: pushes per speed of the recordings measured before and
    after, :data:`MEASURE_SPACING` apart; None measures the plain table on the diagnosed
    recordings' matching-on trials and the compensated one with as many pushes as those (the
    cheapest: the slow test); a number records the plain table again after the diagnosis, like
    the compensated one, with that many pushes per speed.
    """
    from refbike.diagnosis.safety_models import check_compensated

    t0 = time.monotonic()
    design = thesis_design()
    folder.mkdir(parents=True, exist_ok=True)
    args = ["--loop-hz", f"{loop_hz:g}", "--noise", f"{SENSOR_NOISE:g}", "--seed", str(seed)]
    if effects:
        args += ["--effects", effects]
    with running_simbike(*args) as url, SerialTransport(url, baudrate=None, reply_timeout=2.0) as transport:
        rig = Rig(transport, folder)
        pushed = push_table(transport, plain_table(design), who="bench").ok
        diagnosed_pushes = (PUSHES, PUSH_SPACING) if pushes is None else (pushes, MEASURE_SPACING)
        for table_on in (False, True):
            for v in impulse_speeds:
                rig.impulse(v, table_on, pushes=diagnosed_pushes[0], spacing=diagnosed_pushes[1])
            for f in sine_frequencies:
                rig.sine(4.0, f, table_on)
        diagnosed = len(rig.trials)
        first = rig.manifest("recorded-plain", rig.trials)
        report = diagnose(load_experiment(first), progress=None)
        dm = diagnosed_model(report)
        result = design_compensation(design, dm)
        safety = check_compensated(design, dm, result)
        if measure_pushes is None:
            plain_trials = [t for t in rig.trials if t["kind"] == "impulse" and t["controller"] == "mm"]
        else:
            for v in impulse_speeds:  # the plain table is still on the bike
                rig.impulse(v, True, subfolder="impulse-plain", pushes=measure_pushes, spacing=MEASURE_SPACING)
            plain_trials = rig.trials[diagnosed:]
        table = DeviceTable.from_contract(result.to_dict())
        pushed = pushed and push_table(transport, table, who="bench").ok
        before = len(rig.trials)
        measured = diagnosed_pushes if measure_pushes is None else (measure_pushes, MEASURE_SPACING)
        for v in impulse_speeds:
            rig.impulse(v, True, subfolder="impulse-compensated", pushes=measured[0], spacing=measured[1])
        second = rig.manifest("recorded-compensated", rig.trials[before:])
    plain_manifest = rig.manifest("plain-mm", plain_trials)
    speeds = [float(v) for v in impulse_speeds]
    label = " + ".join(f"{e.name}({', '.join(f'{k}={v:.3g}' for k, v in e.parameters.items())})" for e in dm.effects) or "nothing"
    from refbike.dynamics.compensation import CompensatedController
    from refbike.dynamics.gain_table import TableController

    model = dm.model()
    compensated = CompensatedController(TableController(result.table), result.compensation, coulomb_slope=False)
    (raw_plain, n_plain), (raw_comp, n_comp) = measured_fits(plain_manifest), measured_fits(second)
    fits = {"plain": raw_plain, "compensated": raw_comp,
            "plain_debiased": debiased_fits(plain_manifest, design, design, model),
            "compensated_debiased": debiased_fits(second, design, compensated, model, result.compensation)}
    return CaseResult(effects or "none", label, speeds, reference_weave(design, speeds), fits,
                      {"plain": n_plain, "compensated": n_comp}, measured[0],
                      result.compensation.to_dict(), safety.passed, pushed, time.monotonic() - t0, result.uncompensable)
