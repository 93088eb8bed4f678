"""Diagnosis: why the bike's recordings differ from the model, and by how much (contract section 4).

The effect library (:mod:`.effects`, one class per effect of the contract's vocabulary) and what
effects do to the loop (:mod:`.perturbation`: :class:`Perturbation`, the linear
:class:`EffectLoop`); the bike's sampled 100 Hz loop (:mod:`.discrete`) and the trial simulator
(:mod:`.simulate`); what an experiment measured (:mod:`.observations`), where it disagrees with
the model (:mod:`.localise`) and the model's like-for-like predictions (:mod:`.predict`);
hypotheses fitted jointly (:mod:`.fitting`), the model search (:mod:`.search`, its fits on Dask
through :mod:`.cluster`), the winner's held-out checks (:mod:`.held_out`) and the report
(:func:`refbike.diagnosis.report.diagnose`); validation on other recordings (:mod:`.validate`),
compensation design (:mod:`.compensate`) and the safety gate's view of it (:mod:`.safety_models`);
synthetic experiments with concealed effects (:mod:`.synthetic`) and the blind suite built on
them (:mod:`.blind`).
"""

from .effects import EFFECT_TYPES, Effect, make_effect
from .perturbation import EffectLoop, Perturbation, perturbation
from .simulate import QUIET, NoiseModel, impulse_trial, simulate, sine_trial, write_teensy_log
from .synthetic import SyntheticExperiment, generate_experiment, random_effect

__all__ = [
    "EFFECT_TYPES", "Effect", "EffectLoop", "Perturbation", "make_effect", "perturbation",
    "NoiseModel", "QUIET", "simulate", "impulse_trial", "sine_trial", "write_teensy_log",
    "SyntheticExperiment", "generate_experiment", "random_effect",
]
