"""Exceptions of the device bridge, typed by who detected the fault.

``BridgeError`` is the root. Below it:

- ``ProtocolError``: the host's codec found bytes it cannot accept (``FrameError`` for bad COBS,
  size or version, ``CrcError`` for a checksum mismatch, ``MessageError`` for a well-framed but
  malformed body, ``SchemaMismatch`` when host and firmware disagree on the table layout).
- ``DeviceError``: the bicycle itself reported the fault (``DeviceNack`` carries its code,
  ``DeviceRebooted`` when its boot id changed under us).
- ``LinkError``: the transport could not get bytes across (``LinkTimeout`` after the bounded
  retries, ``LinkLost`` when the port or socket went away and could not be reopened).
- ``PushError``: a push failed; it carries the ``PushResult`` that was logged.
"""

from __future__ import annotations

from typing import Any

from device_bridge.codes import MessageType, NackCode

__all__ = [
    "BridgeError",
    "ProtocolError",
    "FrameError",
    "CrcError",
    "MessageError",
    "SchemaMismatch",
    "DeviceError",
    "DeviceNack",
    "DeviceRebooted",
    "LinkError",
    "LinkTimeout",
    "LinkLost",
    "TableError",
    "PushError",
]


class BridgeError(Exception):
    """Root of every error raised by ``device_bridge``."""


class ProtocolError(BridgeError):
    """The host-side codec rejected bytes or a message."""


class FrameError(ProtocolError):
    """A frame is not valid COBS, is too short or too long, or has an unknown protocol major."""


class CrcError(FrameError):
    """A frame decoded but its CRC-32 does not match its content."""


class MessageError(ProtocolError):
    """A frame is intact but its body does not match the layout of its message type."""


class SchemaMismatch(ProtocolError):
    """Host and firmware disagree on the protocol version or the gain-table schema id."""


class DeviceError(BridgeError):
    """The device reported a fault (or behaved in a way only the device can explain)."""


class DeviceNack(DeviceError):
    """The device refused a request.

    Parameters
    ----------
    request_type : int
        Message type the device refused.
    code : int
        ``NackCode`` value sent by the device.
    detail : int
        Code-specific detail (for ``OUT_OF_ORDER`` the offset the device expects).
    """

    def __init__(self, request_type: int, code: int, detail: int = 0) -> None:
        try:
            code_name = NackCode(code).name
        except ValueError:
            code_name = f"code {code}"
        try:
            type_name = MessageType(request_type).name
        except ValueError:
            type_name = f"type 0x{request_type:02x}"
        super().__init__(f"device refused {type_name}: {code_name} (detail {detail})")
        self.request_type = request_type
        self.code = code
        self.detail = detail


class DeviceRebooted(DeviceError):
    """The device's boot id changed: it restarted and lost any staged transfer."""


class LinkError(BridgeError):
    """The transport could not exchange bytes with the device."""


class LinkTimeout(LinkError):
    """No valid reply arrived before the deadline, after every allowed retry."""


class LinkLost(LinkError):
    """The port or socket closed and could not be reopened within the allowed attempts."""


class TableError(BridgeError, ValueError):
    """A gain table is malformed (shapes, non-finite values, speeds not increasing, too large)."""


class PushError(BridgeError):
    """A push ended without activating the new table; ``result`` is the logged record."""

    def __init__(self, message: str, result: Any) -> None:
        super().__init__(message)
        self.result = result
