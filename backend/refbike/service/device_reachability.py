"""Whether a registered device answers now: a HELLO for protocol devices, a line of telemetry for
the legacy CSV firmware. A probe takes at most about two seconds and is blocking I/O: call it from
a worker thread (a sync route), never on the event loop."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

import serial

from device_bridge.errors import BridgeError
from device_bridge.push import connect
from device_bridge.transport import SerialTransport
from device_bridge.url_policy import open_serial
from refbike.store.models import Device

__all__ = ["probe_device", "is_legacy_csv"]

_LEGACY_WAIT_S = 1.5


def is_legacy_csv(device: Device, requested: bool | None = None) -> bool:
    """True for a device that streams plain CSV (the existing firmware): its notes say ``legacy-csv``."""
    if requested is not None:
        return bool(requested)
    return "legacy-csv" in (device.notes or "").lower()


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:300]


def probe_device(url: str, legacy_csv: bool) -> dict[str, Any]:
    """Probe the device at pyserial ``url``.

    Returns
    -------
    dict
        ``reachable`` (bool), ``detail`` (what answered, or why nothing did), ``firmware``
        (its version text, protocol devices only) and ``checked_at`` (UTC).
    """
    now = datetime.now(UTC)
    if legacy_csv:
        try:
            with open_serial(url, baudrate=115200, timeout=_LEGACY_WAIT_S) as port:  # the URL allow-list applies
                data = port.read(256)
        except (BridgeError, serial.SerialException, OSError, ValueError) as exc:
            return {"reachable": False, "detail": _first_line(exc), "firmware": None, "checked_at": now}
        ok = b"\n" in data
        return {"reachable": ok, "firmware": None, "checked_at": now,
                "detail": "telemetry lines arrive" if ok else f"no telemetry line within {_LEGACY_WAIT_S:g} s"}
    try:
        with SerialTransport(url, reply_timeout=0.3, retries=2, reconnect_attempts=0) as link:
            hello = connect(link)
    except (BridgeError, serial.SerialException, OSError, ValueError) as exc:
        return {"reachable": False, "detail": _first_line(exc), "firmware": None, "checked_at": now}
    return {"reachable": True, "detail": f"answers HELLO (protocol {hello.protocol_version})",
            "firmware": hello.firmware_version, "checked_at": now}
