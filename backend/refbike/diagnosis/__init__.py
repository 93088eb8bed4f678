"""Diagnosis: the effect library, sampled simulation and synthetic experiments (issue 6, foundation).

Modules: :mod:`.effects` (the contract's effect vocabulary, :class:`Perturbation`, the linear
:class:`EffectLoop`), :mod:`.simulate` (100 Hz ZOH trial simulator, Teensy log writer),
:mod:`.synthetic` (experiments with concealed effects for blind tests). Still to come:
mismatch localisation, joint fits, ranking and the report of contract section 4.
"""

from .effects import EFFECT_TYPES, Effect, make_effect
from .perturbation import EffectLoop, Perturbation, perturbation
from .simulate import NoiseModel, QUIET, impulse_trial, simulate, sine_trial, write_teensy_log
from .synthetic import SyntheticExperiment, generate_experiment, random_effect

__all__ = [
    "EFFECT_TYPES", "Effect", "EffectLoop", "Perturbation", "make_effect", "perturbation",
    "NoiseModel", "QUIET", "simulate", "impulse_trial", "sine_trial", "write_teensy_log",
    "SyntheticExperiment", "generate_experiment", "random_effect",
]
