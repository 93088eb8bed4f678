"""A simulated steer-by-wire bicycle that speaks the RefBike wire protocol.

Run it as ``python -m device_bridge.simbike --listen socket://127.0.0.1:PORT`` (or ``--pty``);
see ``python -m device_bridge.simbike --help``.
"""

from __future__ import annotations

from device_bridge.simbike.bicycle import SilGains, SimulatedBicycle, default_plant_path
from device_bridge.simbike.firmware import FIRMWARE_VERSION, Flash, SimulatedFirmware
from device_bridge.simbike.server import BikeServer, FaultCounts, FaultPlan
from device_bridge.simbike.table_store import StoredTable, TableStore

__all__ = [
    "FIRMWARE_VERSION",
    "BikeServer",
    "FaultCounts",
    "FaultPlan",
    "Flash",
    "SilGains",
    "SimulatedBicycle",
    "SimulatedFirmware",
    "StoredTable",
    "TableStore",
    "default_plant_path",
]
