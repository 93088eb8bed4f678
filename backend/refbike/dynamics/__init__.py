"""Pure numerics of RefBike: no I/O, no web, no database, and nothing else of ours imported.

Modules, one concept each:

- :mod:`~refbike.dynamics.parameters`: parameter sets, validation, uncertainties, file formats
- :mod:`~refbike.dynamics.whipple`: the benchmark matrices M, C1, K0, K2 and A(v), B
- :mod:`~refbike.dynamics.modes`: eigenvalues over speed, mode tracking, labels, critical speeds, bands
- :mod:`~refbike.dynamics.matching`: the lean-row conditions and the dependent-parameter solver
- :mod:`~refbike.dynamics.feasibility`: physical feasibility and the nearest feasible reference
- :mod:`~refbike.dynamics.controllers`: SIL, model-matching gains, F_total
- :mod:`~refbike.dynamics.closed_loop`: plant + controller loops and frequency responses
- :mod:`~refbike.dynamics.gain_table`: interpolation tables with a guaranteed weave accuracy
"""
