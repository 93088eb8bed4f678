"""The safety gate's view of a compensated table under the diagnosed model and its intervals.

:func:`refbike.dynamics.safety.check_gain_table` judges a table on the nominal plant (continuous
loop, compensation linearised at rest). A compensated table is pushed *because* the bike is not
nominal, so it must also be stable under the diagnosed model (the sampled 100 Hz loop with its
delay, tyre slip, sensor and motor errors) and under that model with each parameter at either
end of its 95 % interval. At rest the true Coulomb friction is left out (it might not stick)
while the compensation's tanh slope is kept: the conservative linearisation.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from refbike.dynamics.closed_loop import reference_loop
from refbike.dynamics.controllers import ModelMatching
from refbike.dynamics.gain_table import TableController
from refbike.dynamics.safety import SafetyLimits, SafetyReport, check_gain_table

from .compensate import CompensationDesign, DiagnosedModel, _loop, loop_growth
from .predict import Model

__all__ = ["model_growth", "check_compensated"]


def model_growth(design: ModelMatching, model: Model, result: CompensationDesign, rate_hz: float = 100.0) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """Largest real part (1/s) of the sampled loop of ``model`` with the compensated table, per true speed."""
    ctl = TableController(result.table)

    def growth(speeds: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array([loop_growth(_loop(design.plant, ctl, result.compensation, model, float(v), 1.0, rate_hz, slope=True))
                         for v in np.asarray(speeds, dtype=float).reshape(-1)])
    return growth


def check_compensated(design: ModelMatching, dm: DiagnosedModel, result: CompensationDesign, *, rate_hz: float = 100.0,
                      limits: SafetyLimits = SafetyLimits()) -> SafetyReport:
    """The gate for a compensated table: nominal plant, diagnosed model, the model at its interval
    edges, and the alternatives the diagnosis allows (``dm.alternatives``)."""
    models: dict[str, Any] = {}
    if dm.effects:
        models["the diagnosed model"] = model_growth(design, dm.model(), result, rate_hz)
        for name, model in dm.edges():
            models[f"the diagnosed model with {name}"] = model_growth(design, model, result, rate_hz)
    for name, effects in dm.alternatives:
        models[name] = model_growth(design, dm.model(effects), result, rate_hz)
    return check_gain_table(design.plant, result.table, reference_loop(design.reference, design.sil), limits,
                            compensation=result.compensation, models=models)
