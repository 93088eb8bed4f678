"""Telemetry recording into Teensy logs.

The log format (header, columns, 5-decimal rows, atomic writing) lives in
:mod:`refbike.trials.teensy_writer`, beside its reader; this module only feeds it. Two sources:

- ``FramedTelemetryRecorder``: TELEMETRY frames from a bike that speaks the protocol (the
  simulated bike, or firmware built on ``device_bridge/firmware``);
- ``CsvStreamRecorder``: the plain CSV stream of the existing firmware (115200 baud), read line by
  line from any pyserial URL.

Both write to ``<path>.part`` and rename on ``stop()``, so a trial file is never half-written.
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path
from typing import Any

import serial

from device_bridge.errors import BridgeError, LinkError
from device_bridge.messages import Ack, Message, Telemetry, TelemetryControl
from device_bridge.transport import SerialTransport
from device_bridge.url_policy import UrlPolicy, open_serial
from refbike.trials.teensy_log import parse_teensy_row
from refbike.trials.teensy_writer import TeensyLogWriter

__all__ = ["FramedTelemetryRecorder", "CsvStreamRecorder"]

_PUMP_YIELD_S = 0.0005  # pause between the recorder's reads, s


class FramedTelemetryRecorder:
    """Record TELEMETRY frames into a Teensy log.

    The recorder installs itself as the transport's ``on_unsolicited`` handler; a background
    thread keeps reading while no request is in flight.

    Attributes
    ----------
    rows : int
        Rows written.
    gaps : int
        Loops missing from the stream (by the frames' loop counter).
    """

    def __init__(self, transport: SerialTransport) -> None:
        self.transport = transport
        self.writer: TeensyLogWriter | None = None
        self.rows = 0
        self.gaps = 0
        self._last_loop: int | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._previous_handler: Any = None
        self.error: BridgeError | None = None

    def start(self, path: str | os.PathLike[str]) -> None:
        """Open ``path`` and ask the device to stream."""
        self.writer = TeensyLogWriter(path)
        self._previous_handler = self.transport.on_unsolicited
        self.transport.on_unsolicited = self._on_message
        self.transport.request(TelemetryControl(1), Ack)
        self._stop.clear()
        self._thread = threading.Thread(target=self._pump, name="telemetry-recorder", daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        while not self._stop.is_set():
            try:
                self.transport.poll(0.02)
            except LinkError as exc:
                self.error = exc
                return
            # let a request waiting for the transport's lock have it: a lock released and taken
            # straight back is rarely handed over, and a PERTURB or SET_CONTROLLER sent while
            # recording then waited seconds (frames queue in the OS buffer meanwhile, none is lost)
            time.sleep(_PUMP_YIELD_S)

    def _on_message(self, message: Message) -> None:
        if isinstance(message, Telemetry) and self.writer is not None:
            if self._last_loop is not None and message.loop_count > self._last_loop + 1:
                self.gaps += message.loop_count - self._last_loop - 1
            self._last_loop = message.loop_count
            self.writer.write_row(message.values)
            self.rows += 1
        if self._previous_handler is not None:
            self._previous_handler(message)

    def stop(self) -> Path:
        """Ask the device to stop streaming, finish the file and return its path."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        try:
            self.transport.request(TelemetryControl(0), Ack)
        except BridgeError as exc:
            self.error = exc
        finally:
            self.transport.on_unsolicited = self._previous_handler
        assert self.writer is not None, "stop() without start()"
        return self.writer.close()


class CsvStreamRecorder:
    """Record the existing firmware's plain CSV stream from a pyserial URL.

    Lines that are not 13 numbers (the header, a line cut by a reconnect) are skipped and
    counted in ``skipped``.
    """

    def __init__(self, url: str, *, baudrate: int = 115200, policy: UrlPolicy | None = None) -> None:
        self.url = url
        self.baudrate = baudrate
        self.policy = policy  # the URLs that may be opened; default the process's
        self.rows = 0
        self.skipped = 0
        self.error: Exception | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.writer: TeensyLogWriter | None = None

    def start(self, path: str | os.PathLike[str]) -> None:
        self.writer = TeensyLogWriter(path)
        try:
            port = open_serial(self.url, self.policy, baudrate=self.baudrate, timeout=0.05)
        except LinkError:
            self.writer.close()
            raise
        self._stop.clear()
        self._thread = threading.Thread(target=self._pump, args=(port,), name="csv-recorder", daemon=True)
        self._thread.start()

    def _pump(self, port: Any) -> None:
        pending = b""
        synced = False  # the first line may have been cut by our connecting mid-stream
        try:
            while not self._stop.is_set():
                data = port.read(max(1, port.in_waiting))
                if not data:
                    continue
                pending += data
                *lines, pending = pending.split(b"\n")
                for raw in lines:
                    if not synced:
                        synced = True
                        continue
                    row = parse_teensy_row(raw.decode("ascii", errors="replace"))
                    if row is None:
                        self.skipped += 1
                        continue
                    assert self.writer is not None
                    self.writer.write_row(row)
                    self.rows += 1
        except (serial.SerialException, OSError) as exc:
            self.error = exc
        finally:
            port.close()

    def stop(self) -> Path:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        assert self.writer is not None, "stop() without start()"
        return self.writer.close()
