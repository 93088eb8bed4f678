"""Demo data shipped inside the package (used when ``shared/`` is absent).

``THESIS_PLANT`` is a verbatim copy of ``shared/data/sbw-thesis-2024/plant.json`` (the thesis
bicycle, Table 3-1); ``BENCHMARK`` is the Meijaard et al. (2007) benchmark bicycle;
``THESIS_DESIGN`` is the thesis's reference design (trail 0.0803 -> 0.0763 m, five dependent
parameters, solved at 5 m/s as in Table 3-1).
"""

from __future__ import annotations

from typing import Any

__all__ = ["BENCHMARK", "THESIS_PLANT", "THESIS_DESIGN"]

BENCHMARK: dict[str, Any] = {'name': 'Benchmark bicycle (Meijaard et al. 2007)',
 'parameters': {'w': 1.02,
                'c': 0.08,
                'lam': 0.3141592653589793,
                'g': 9.81,
                'rR': 0.3,
                'mR': 2.0,
                'IRxx': 0.0603,
                'IRyy': 0.12,
                'xB': 0.3,
                'zB': -0.9,
                'mB': 85.0,
                'IBxx': 9.2,
                'IBxz': 2.4,
                'IByy': 11.0,
                'IBzz': 2.8,
                'xH': 0.9,
                'zH': -0.7,
                'mH': 4.0,
                'IHxx': 0.05892,
                'IHxz': -0.00756,
                'IHyy': 0.06,
                'IHzz': 0.00708,
                'rF': 0.35,
                'mF': 3.0,
                'IFxx': 0.1405,
                'IFyy': 0.28},
 'notes': 'Published benchmark parameters.'}

THESIS_PLANT: dict[str, Any] = {'name': 'TU Delft steer-by-wire bicycle (thesis Table 3-1, controlled bicycle)',
 'parameters': {'w': 1.036,
                'c': 0.0803,
                'lam': 0.317649923862968,
                'g': 9.81,
                'rR': 0.3498,
                'mR': 10.12,
                'IRxx': 0.104,
                'IRyy': 0.1641,
                'xB': 0.462,
                'zB': -0.698,
                'mB': 20.9,
                'IBxx': 1.64,
                'IBxz': 0.654,
                'IBzz': 1.94,
                'xH': 0.944,
                'zH': -0.595,
                'mH': 0.6,
                'IHxx': 0.0098,
                'IHxz': -0.00044,
                'IHzz': 0.00396,
                'rF': 0.3498,
                'mF': 1.78,
                'IFxx': 0.0644,
                'IFyy': 0.1289},
 'uncertainty': {'w': 0.01,
                 'c': 0.01,
                 'lam': 0.017453292519943295,
                 'rR': 0.005,
                 'mR': 0.1,
                 'IRxx': '20%',
                 'IRyy': '20%',
                 'xB': 0.05,
                 'zB': 0.05,
                 'mB': 0.6,
                 'IBxx': [0.64, 1.36],
                 'IBzz': [0.94, 1.06],
                 'IBxz': [1.154, 0.346],
                 'xH': 0.05,
                 'zH': 0.05,
                 'mH': 0.6,
                 'IHxx': [0.0098, 0.0902],
                 'IHzz': [0.00396, 0.09604],
                 'IHxz': [0.00956, 0.01044],
                 'rF': 0.005,
                 'mF': 0.1,
                 'IFxx': '20%',
                 'IFyy': '20%'},
 'notes': 'Measured except IBxx, IBzz, IBxz, IHxx, IHzz, IHxz (estimated from similar bicycles). '
          "IByy and IHyy not given. Uncertainties are the thesis's estimated maximum measurement "
          'errors.'}

THESIS_DESIGN: dict[str, Any] = {
    "name": "Thesis reference (trail 0.0763 m)",
    "changes": {"c": 0.0763},
    "dependent": ["IRyy", "IBxx", "IBxz", "IFyy", "zB"],
    "solve_at": 5.0,
}
