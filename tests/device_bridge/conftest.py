"""Fixtures of the device-bridge tests: a random generator and a simulated bike server."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from device_bridge.simbike import BikeServer, FaultPlan, SimulatedBicycle, SimulatedFirmware


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240611)


@pytest.fixture
def bike_server(request: pytest.FixtureRequest) -> Iterator[BikeServer]:
    """A simulated bike on a loopback socket, unpaced, stopped after the test.

    Parametrise indirectly with a dict of ``BikeServer`` keyword arguments if needed.
    """
    options = dict(getattr(request, "param", {}) or {})
    bicycle = SimulatedBicycle() if options.pop("with_bicycle", True) else None
    firmware = SimulatedFirmware(bicycle, seed=1)
    server = BikeServer(firmware, options.pop("endpoint", "socket://127.0.0.1:0"), baudrate=options.pop("baudrate", None),
                        faults=options.pop("faults", FaultPlan()), **options)
    server.start()
    try:
        yield server
    finally:
        server.stop()
