"""Synthetic experiments for blind tests: a manifest and Teensy logs with concealed effects.

:func:`generate_experiment` simulates the thesis's protocol (impulse trials with matching off and
on over a speed range, sine trials at 4 m/s over 1-3 Hz) for a nominal plant with the given
effects, writes the logs with the thesis's file names plus ``plant.json`` and ``experiment.json``
(contract section 2) into a folder, and returns the truth separately: nothing in the folder
names the effects. :func:`random_effect` draws one effect from its prior for a blind suite.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from refbike.dynamics.controllers import THESIS_SIL, Controller, ModelMatching, SilController, SilOnly
from refbike.dynamics.matching import solve_reference
from refbike.dynamics.parameters import ParameterSet, save_parameter_set

from .discrete import sampled_loop
from .effects import EFFECT_TYPES, Effect, ParameterErrorEffect, make_effect
from .perturbation import Perturbation, perturbation
from .simulate import NoiseModel, impulse_trial, sine_trial, write_teensy_log

__all__ = ["SyntheticExperiment", "generate_experiment", "random_effect", "BLIND_EFFECTS", "THESIS_MATCHING"]

#: the thesis's matching design (manifest form)
THESIS_MATCHING: Mapping[str, Any] = {"changed": {"c": 0.0763}, "dependent": ["IRyy", "IBxx", "IBxz", "IFyy", "zB"],
                                      "solve_at": "each_speed"}
#: effects :func:`random_effect` draws from their priors; tyre slip is left out because its literature
#: prior (0.175-0.3 m) makes this rig's SIL loop diverge at 1.5 m/s: :data:`refbike.diagnosis.blind.BLIND_CASES`
#: draws it from the lengths the trials can run with
BLIND_EFFECTS: tuple[str, ...] = ("steer_viscous_friction", "steer_coulomb_friction", "motor_torque_gain",
                                  "fork_encoder_scale", "lean_rate_gyro_scale", "speed_sensor_calibration",
                                  "control_delay", "parameter_error")
#: parameters a blind parameter error is drawn for (those the thesis found to matter)
BLIND_PARAMETERS: tuple[str, ...] = ("IBxx", "IBzz", "IFyy", "c", "IHzz")


@dataclass(frozen=True)
class SyntheticExperiment:
    """Where a generated experiment is and what is concealed in it.

    Attributes
    ----------
    manifest : Path
        ``experiment.json``; load it with :func:`refbike.trials.manifest.load_experiment`.
    truth : tuple of Effect
        The effects the logs were simulated with (not written to the folder).
    seed : int
    """

    manifest: Path
    truth: tuple[Effect, ...]
    seed: int


def random_effect(rng: np.random.Generator, nominal: ParameterSet, names: Sequence[str] = BLIND_EFFECTS) -> Effect:
    """One effect drawn uniformly from its prior (``parameter_error``: one of :data:`BLIND_PARAMETERS`)."""
    name = str(rng.choice(list(names)))
    if name == "parameter_error":
        param = str(rng.choice([p for p in BLIND_PARAMETERS if p in nominal]))
        lo, hi = ParameterErrorEffect(parameter=param, value=nominal[param]).prior_for(nominal)[param]
        return ParameterErrorEffect(parameter=param, value=float(rng.uniform(lo, hi)))
    cls = EFFECT_TYPES[name]
    return make_effect(name, {k: float(rng.uniform(*r)) for k, r in cls.PRIOR.items()})


def _kph(v: float) -> str:
    return f"{v * 3.6:.1f}"


#: fastest divergence a trial can be recorded with, 1/s (a slow one is caught by the rider)
MAX_GROWTH_RATE = 0.5


def _check_stable(nominal: ParameterSet, controllers: Mapping[str, Controller], p: Perturbation,
                  speeds: Sequence[float], rate_hz: float = 100.0) -> None:
    """Refuse effects that make a trial's loop diverge fast: no lab could record that trial.

    A loop that grows more slowly than ``MAX_GROWTH_RATE`` (e.g. the thesis design at 5 m/s
    with a speed-sensor error, e-folding in 8 s) is still ridden and recorded.
    """
    for name, ctl in controllers.items():
        for v in speeds:
            loop = sampled_loop(nominal, ctl, float(v), p, fork_rate="backward_difference", rate_hz=rate_hz)
            growth = float(np.log(np.max(np.abs(np.linalg.eigvals(loop.M))))) * rate_hz
            if growth > MAX_GROWTH_RATE:
                cause = "with these effects" if p != Perturbation() else "even without effects (the controller does not stabilise this bicycle there)"
                raise ValueError(f"effects: the {name} loop diverges at {v:g} m/s {cause} (e-folding "
                                 f"in {1 / growth:.2g} s); the bike could not be ridden there")


def generate_experiment(folder: str | os.PathLike[str], nominal: ParameterSet, effects: Sequence[Effect] = (), *,
                        sil: SilController = THESIS_SIL, matching: Mapping[str, Any] | None = THESIS_MATCHING,
                        impulse_speeds: Sequence[float] = (1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0),
                        sine_speed: float = 4.0, sine_frequencies: Sequence[float] = (1.0, 1.5, 2.0, 2.5, 3.0),
                        noise: NoiseModel = NoiseModel(), seed: int = 0) -> SyntheticExperiment:
    """Simulate an experiment with ``effects`` and write it to ``folder``.

    The controller runs the firmware's law: gains scheduled on the measured speed, the fork rate
    from the backward difference of the measured fork angle. Effects that make any trial's loop
    unstable are refused (``ValueError``) before anything is written.

    Parameters
    ----------
    folder : path
        Created if missing; ``experiment.json``, ``plant.json``, ``impulse/`` and ``sine-4mps/``.
    nominal : ParameterSet
        The plant as the lab believes it is (written as ``plant.json``, used for the gains).
    effects : sequence of Effect
        The concealed truth.
    sil : SilController
    matching : mapping or None
        The manifest's ``controller.matching`` (None: matching-off trials only).
    impulse_speeds : sequence of float
        True speeds of the impulse trials, m/s (one off and, with matching, one on each).
    sine_speed : float
        m/s.
    sine_frequencies : sequence of float
        Hz.
    noise : NoiseModel
    seed : int
        Seeds every trial's noise (trial i uses ``seed + i``).
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    p = perturbation(effects)
    controllers: dict[str, Controller] = {"sil": SilOnly(sil)}
    if matching is not None:
        ref = solve_reference(nominal, dict(matching["changed"]), list(matching["dependent"]), matching["solve_at"])
        controllers["mm"] = ModelMatching(nominal, ref, sil)
    _check_stable(nominal, controllers, p, sorted(set(impulse_speeds) | {sine_speed}))
    file_tag = {"sil": "normal", "mm": "mm"}
    trials: list[dict[str, Any]] = []
    i = 0
    for ctl_name, ctl in controllers.items():
        for v in impulse_speeds:
            rel = f"impulse/eigen_{file_tag[ctl_name]}_sil{sil.v_avg:g}n{sil.k_low:g}_{_kph(v)}kph.log"
            rec = impulse_trial(nominal, ctl, v, controller_name=ctl_name, perturbation=p, noise=noise, seed=seed + i,
                               fork_rate_source="backward_difference")
            write_teensy_log(rec, folder / rel)
            trials.append({"file": rel, "kind": "impulse", "controller": ctl_name, "speed_mps": float(v)})
            i += 1
        for f in sine_frequencies:
            rel = f"sine-{sine_speed:g}mps/bode_{file_tag[ctl_name]}_{sine_speed:g}mps_{f:.1f}Hz.log"
            rec = sine_trial(nominal, ctl, sine_speed, f, controller_name=ctl_name, perturbation=p, noise=noise,
                             seed=seed + i, fork_rate_source="backward_difference")
            write_teensy_log(rec, folder / rel)
            trials.append({"file": rel, "kind": "sine", "controller": ctl_name, "speed_mps": float(sine_speed),
                           "frequency_hz": float(f)})
            i += 1
    save_parameter_set(nominal, folder / "plant.json")
    controller_doc: dict[str, Any] = {"sil": {"v_avg": sil.v_avg, "k_low": sil.k_low, "k_high": sil.k_high}}
    if matching is not None:
        controller_doc["matching"] = {"changed": dict(matching["changed"]), "dependent": list(matching["dependent"]),
                                      "solve_at": matching["solve_at"]}
    manifest = {"name": "synthetic experiment", "plant": "plant.json", "controller": controller_doc,
                "sample_rate_hz": 100, "trials": trials}
    path = folder / "experiment.json"
    path.write_text(json.dumps(manifest, indent=1) + "\n", encoding="utf-8")
    return SyntheticExperiment(manifest=path, truth=tuple(effects), seed=seed)
