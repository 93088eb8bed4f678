"""Sensitivity of a model-matching design to errors in the measured plant parameters.

- :mod:`~refbike.sensitivity.metrics`: the thesis's eigenvalue and Bode errors of the nominal
  design applied to a true plant, batched over thousands of plants
- :mod:`~refbike.sensitivity.oat`: the one-at-a-time study (thesis Figures 4-1 to 4-3)
- :mod:`~refbike.sensitivity.sobol`: first-order and total Sobol indices (SALib)
- :mod:`~refbike.sensitivity.precision`: measurement precision that keeps the match in tolerance
- :mod:`~refbike.sensitivity.runner`: batches on a Dask cluster (configured or local), progress, cancel
- :mod:`~refbike.sensitivity.job`: :func:`run_sensitivity_job`, the call a background job makes

Dask and SALib are imported only when a study runs, so importing this package stays cheap.
"""

from refbike.sensitivity.job import DEFAULT_OPTIONS, SensitivityOptionError, run_sensitivity_job
from refbike.sensitivity.runner import SCHEDULER_ENV, StudyCancelled

__all__ = ["DEFAULT_OPTIONS", "SCHEDULER_ENV", "SensitivityOptionError", "StudyCancelled", "run_sensitivity_job"]
