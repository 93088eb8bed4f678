"""Helpers shared by the device-bridge tests (a uniquely named module: other test folders have
their own conftest.py, so ``import conftest`` would be ambiguous)."""

from __future__ import annotations

import numpy as np

from device_bridge.table import DeviceImage


def random_table(rng: np.random.Generator, n_rows: int) -> DeviceImage:
    """A valid table with random gains (speeds strictly increasing from 0.5 m/s)."""
    speeds = 0.5 + np.cumsum(rng.uniform(0.05, 1.0, n_rows))
    return DeviceImage(speeds, rng.normal(0.0, 20.0, (n_rows, 4)), rng.normal(0.0, 1.0, (n_rows, 2)))
