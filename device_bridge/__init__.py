"""RefBike device bridge: the wire protocol to the steer-by-wire bicycle and its tools.

- ``framing``, ``messages``: the codec (COBS frames with CRC-32, message layouts), no I/O;
  the protocol is documented in ``device_bridge/PROTOCOL.md``.
- ``transport``: requests over any pyserial URL with deadlines, bounded retries, reconnects.
- ``push``: stage, verify, activate a ``DeviceImage``; returns a ``PushResult`` for the push log.
- ``telemetry``: record TELEMETRY frames or the legacy CSV stream into Teensy logs (the log format
  itself is ``refbike.trials``'s: ``teensy_log`` reads it, ``teensy_writer`` writes it).
- ``simbike``: a simulated bike (``python -m device_bridge.simbike --listen socket://HOST:PORT``).
- ``firmware/``: C++ reference code for the Teensy (frame decoder, table store, interpolation).
"""

from __future__ import annotations

from device_bridge.errors import (
    BridgeError,
    CrcError,
    DeviceError,
    DeviceNack,
    DeviceRebooted,
    FrameError,
    LinkError,
    LinkLost,
    LinkTimeout,
    MessageError,
    ProtocolError,
    PushError,
    SchemaMismatch,
    TableError,
)
from device_bridge.messages import PROTOCOL_VERSION, TELEMETRY_COLUMNS, ControllerMode, PerturbationKind
from device_bridge.push import (
    PushOutcome,
    PushProgress,
    PushResult,
    connect,
    push_table,
    read_status,
    rollback,
    set_controller,
)
from device_bridge.table import MAX_ROWS, TABLE_SCHEMA_ID, DeviceImage
from device_bridge.telemetry import CsvStreamRecorder, FramedTelemetryRecorder
from device_bridge.transport import SerialTransport
from refbike.trials.teensy_writer import TEENSY_HEADER

__all__ = [
    "BridgeError",
    "ControllerMode",
    "CrcError",
    "CsvStreamRecorder",
    "DeviceError",
    "DeviceNack",
    "DeviceRebooted",
    "FrameError",
    "FramedTelemetryRecorder",
    "DeviceImage",
    "LinkError",
    "LinkLost",
    "LinkTimeout",
    "MAX_ROWS",
    "MessageError",
    "PROTOCOL_VERSION",
    "PerturbationKind",
    "ProtocolError",
    "PushError",
    "PushOutcome",
    "PushProgress",
    "PushResult",
    "SchemaMismatch",
    "SerialTransport",
    "TABLE_SCHEMA_ID",
    "TEENSY_HEADER",
    "TELEMETRY_COLUMNS",
    "TableError",
    "connect",
    "push_table",
    "read_status",
    "rollback",
    "set_controller",
]
