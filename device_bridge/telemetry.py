"""Telemetry recording in the Teensy log format.

The format (domain brief section 4): one header line, then one row per 100 Hz loop of the 13
``TELEMETRY_COLUMNS``, comma-separated, 5 decimals, ``\\n`` line ends, no time column.

Two sources:

- ``FramedTelemetryRecorder``: TELEMETRY frames from a bike that speaks the protocol (the
  simulated bike, or firmware built on ``device_bridge/firmware``);
- ``CsvStreamRecorder``: the plain CSV stream of the existing firmware (115200 baud), read line by
  line from any pyserial URL.

Both write to ``<path>.part`` and rename on ``stop()``, so a trial file is never half-written.
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

import serial

from device_bridge.errors import BridgeError, LinkError, ProtocolError
from device_bridge.messages import Ack, Message, Telemetry, TelemetryControl, TELEMETRY_COLUMNS
from device_bridge.transport import SerialTransport

__all__ = [
    "TEENSY_HEADER",
    "format_teensy_row",
    "parse_teensy_row",
    "TeensyLogWriter",
    "FramedTelemetryRecorder",
    "CsvStreamRecorder",
    "trial_file_name",
]

TEENSY_HEADER = ",".join(TELEMETRY_COLUMNS)


def trial_file_name(kind: str, table_on: bool, speed_mps: float, frequency_hz: float | None = None) -> str:
    """The thesis's file-name convention, which carries what the log itself does not.

    ``eigen_{mm|normal}_sil6.5n2_{speed}kph.log`` for impulse trials and
    ``bode_{mm|normal}_{speed}mps_{f}Hz.log`` for sine trials (``mm``: gain table on).

    Parameters
    ----------
    kind : {"impulse", "sine"}
    table_on : bool
        Model matching (the gain table) on, or SIL only.
    speed_mps : float
        Treadmill speed, m/s.
    frequency_hz : float, optional
        Sine frequency, Hz (sine trials only).
    """
    controller = "mm" if table_on else "normal"
    if kind == "impulse":
        return f"eigen_{controller}_sil6.5n2_{round(speed_mps * 3.6, 2):g}kph.log"
    if kind == "sine" and frequency_hz is not None:
        hz = f"{frequency_hz:.2f}".rstrip("0")
        return f"bode_{controller}_{round(speed_mps, 2):g}mps_{hz}{'0' if hz.endswith('.') else ''}Hz.log"
    raise ValueError(f"kind must be 'impulse', or 'sine' with a frequency; got {kind!r}, {frequency_hz!r}")


def format_teensy_row(values: Sequence[float]) -> str:
    """One log line without its newline: 13 values with 5 decimals."""
    if len(values) != len(TELEMETRY_COLUMNS):
        raise ProtocolError(f"a Teensy row has {len(TELEMETRY_COLUMNS)} values, got {len(values)}")
    return ",".join(f"{0.0 if not math.isfinite(v) else v:.5f}" for v in values)


def parse_teensy_row(line: str) -> tuple[float, ...] | None:
    """The 13 values of a data line, or None for the header, blank or garbled lines."""
    parts = line.strip().split(",")
    if len(parts) != len(TELEMETRY_COLUMNS):
        return None
    try:
        return tuple(float(part) for part in parts)
    except ValueError:
        return None


class TeensyLogWriter:
    """Writes a Teensy log atomically: rows go to ``path.part``, ``close()`` renames it.

    Attributes
    ----------
    rows_written : int
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self._part = self.path.with_name(self.path.name + ".part")
        self._file: IO[str] | None = open(self._part, "w", encoding="ascii", newline="\n")
        self._file.write(TEENSY_HEADER + "\n")
        self.rows_written = 0
        self._lock = threading.Lock()

    def write_row(self, values: Sequence[float]) -> None:
        with self._lock:
            if self._file is None:
                return
            self._file.write(format_teensy_row(values) + "\n")
            self.rows_written += 1

    def close(self) -> Path:
        """Flush, fsync and rename into place; return the final path."""
        with self._lock:
            if self._file is not None:
                self._file.flush()
                os.fsync(self._file.fileno())
                self._file.close()
                self._file = None
                os.replace(self._part, self.path)
        return self.path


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

    def __init__(self, url: str, *, baudrate: int = 115200) -> None:
        self.url = url
        self.baudrate = baudrate
        self.rows = 0
        self.skipped = 0
        self.error: Exception | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.writer: TeensyLogWriter | None = None

    def start(self, path: str | os.PathLike[str]) -> None:
        self.writer = TeensyLogWriter(path)
        try:
            port = serial.serial_for_url(self.url, baudrate=self.baudrate, timeout=0.05)
        except (serial.SerialException, OSError, ValueError) as exc:
            self.writer.close()
            raise LinkError(f"cannot open {self.url}: {exc}") from exc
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
