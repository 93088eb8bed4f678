"""The plant's stated uncertainty as a prior on its parameters.

A parameter set may state, per parameter, an uncertainty ``(minus, plus)`` (contract section 1).
The diagnosis reads it as one standard deviation on each side of the stated value (a split
normal: BicycleParameters' ``value+/-std`` is the symmetric case), so a parameter error fitted
``k`` sigmas from its stated value costs ``k**2`` in the criterion that ranks the hypotheses,
and one beyond :data:`IMPLAUSIBLE_SIGMAS` is reported as implausible against the measurement.

Parameters without a stated uncertainty (or with a zero one) carry no prior: their errors are
fitted exactly as before the prior existed. Everything here is pure arithmetic on a
:class:`~refbike.dynamics.parameters.ParameterSet`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from refbike.dynamics.parameters import OPTIONAL_NAMES, REQUIRED_NAMES, ParameterSet

__all__ = ["IMPLAUSIBLE_SIGMAS", "BOUND_SIGMAS", "stated_sigma", "sigmas_from_stated", "uncertain_parameters",
           "symmetric_sigma"]

#: a fitted parameter further than this many stated sigmas from its stated value is implausible
IMPLAUSIBLE_SIGMAS = 2.0
#: a parameter error with a stated uncertainty is fitted within this many sigmas of its value (the
#: prior, not the bound, keeps it near: the bound only stops a fit running off to absurd values)
BOUND_SIGMAS = 3.0


def stated_sigma(nominal: ParameterSet, name: str) -> tuple[float, float] | None:
    """The stated one-sigma uncertainty ``(minus, plus)`` of ``name`` (its unit), or None when
    the parameter set states none (or a zero one) for it. A one-sided uncertainty (one side 0)
    is a hard wall on that side."""
    pair = nominal.uncertainty.get(name)
    if pair is None or not max(pair) > 0:
        return None
    return float(pair[0]), float(pair[1])


def symmetric_sigma(nominal: ParameterSet, name: str) -> float:
    """One sigma for linear propagation (the mean of the two sides), in the parameter's unit;
    0 without a stated uncertainty."""
    pair = stated_sigma(nominal, name)
    return 0.0 if pair is None else 0.5 * (pair[0] + pair[1])


def sigmas_from_stated(nominal: ParameterSet, name: str, value: float) -> float | None:
    """How many stated sigmas ``value`` lies from the stated value (signed: positive above,
    measured with the side's own sigma); None without a stated uncertainty."""
    pair = stated_sigma(nominal, name)
    if pair is None:
        return None
    d = float(value) - nominal[name]
    side = pair[1] if d > 0 else pair[0]
    if side == 0:
        return 0.0 if d == 0 else math.copysign(math.inf, d)
    return d / side


def uncertain_parameters(nominal: ParameterSet, names: Sequence[str] | None = None) -> list[str]:
    """Parameters of the linear model (``names``, default all but those that do not enter it)
    with a stated uncertainty, in the paper's order."""
    pool = [n for n in (names or REQUIRED_NAMES) if n not in OPTIONAL_NAMES]
    return [n for n in REQUIRED_NAMES if n in pool and stated_sigma(nominal, n) is not None]
