"""The simulated bike's link: serves ``SimulatedFirmware`` on a TCP socket or a pty.

It paces bytes like a UART at ``baudrate`` in both directions (a frame is handed to the firmware
when its last byte would have arrived, and a reply reaches the host when its last byte would
have left), runs the 100 Hz loop, and injects the faults of a ``FaultPlan``.
"""

from __future__ import annotations

import os
import random
import select
import socket
import threading
import time
from dataclasses import dataclass, replace
from typing import Literal

from device_bridge.messages import SimFault
from device_bridge.simbike.firmware import SimulatedFirmware
from refbike.trials.teensy_writer import TEENSY_HEADER, format_teensy_row

__all__ = ["FaultPlan", "FaultCounts", "BikeServer"]

_TX_BACKLOG_LIMIT = 2048  # bytes queued before telemetry frames are dropped (UART ring buffer)


@dataclass(frozen=True)
class FaultPlan:
    """Probabilities of injected faults.

    Attributes
    ----------
    drop_byte, flip_byte : float
        Per byte, in each direction: the byte vanishes / one of its bits flips.
    disconnect : float
        Per request frame: the link drops (TCP: the connection is closed; pty: ``blackout_s``
        of silence), before or after the device handled the request.
    reboot : float
        Per request frame: the device reboots, before or after handling it (reply lost).
    slow_reply : float
        Per request frame: the reply is held back ``slow_reply_s`` seconds.
    seed : int or None
    """

    drop_byte: float = 0.0
    flip_byte: float = 0.0
    disconnect: float = 0.0
    reboot: float = 0.0
    slow_reply: float = 0.0
    slow_reply_s: float = 0.05
    reboot_downtime_s: float = 0.01
    blackout_s: float = 0.05
    seed: int | None = None

    @classmethod
    def parse(cls, text: str) -> FaultPlan:
        """From ``"drop_byte=0.001,reboot=0.01,seed=3"`` (the CLI's ``--faults``)."""
        values: dict[str, float | int] = {}
        for item in filter(None, (part.strip() for part in text.split(","))):
            name, _, raw = item.partition("=")
            if name not in cls.__dataclass_fields__:
                raise ValueError(f"unknown fault {name!r}")
            values[name] = int(raw) if name == "seed" else float(raw)
        return cls(**values)  # type: ignore[arg-type]


@dataclass
class FaultCounts:
    """Faults actually injected."""

    dropped_bytes: int = 0
    flipped_bytes: int = 0
    disconnects: int = 0
    reboots: int = 0
    slow_replies: int = 0
    dropped_telemetry: int = 0


class BikeServer:
    """Serve a simulated bike on ``socket://HOST:PORT`` or a new pty.

    Parameters
    ----------
    firmware : SimulatedFirmware
    endpoint : str
        ``"socket://HOST:PORT"`` (PORT 0 picks a free one) or ``"pty"``.
    baudrate : float or None
        Pace bytes at this rate (8N1); None: as fast as the OS moves them.
    faults : FaultPlan, optional
    loop_hz : float
        Control-loop rate, Hz (0: no loop, protocol only).
    telemetry_format : {"frames", "csv"}
        ``"csv"`` emulates the existing firmware: a plain CSV line per loop, no replies.

    Attributes
    ----------
    url : str
        What a client opens: ``socket://127.0.0.1:PORT`` or the pty's path.
    """

    def __init__(
        self,
        firmware: SimulatedFirmware,
        endpoint: str = "socket://127.0.0.1:0",
        *,
        baudrate: float | None = 115200,
        faults: FaultPlan | None = None,
        loop_hz: float = 100.0,
        telemetry_format: Literal["frames", "csv"] = "frames",
    ) -> None:
        self.firmware = firmware
        self.faults = faults or FaultPlan()
        self.counts = FaultCounts()
        self.byte_time = 0.0 if not baudrate else 10.0 / baudrate
        self.loop_period = 0.0 if not loop_hz else 1.0 / loop_hz
        self.telemetry_format = telemetry_format
        self._rng = random.Random(self.faults.seed)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._client: socket.socket | None = None
        self._listener: socket.socket | None = None
        self._master_fd: int | None = None
        self._slave_fd: int | None = None
        self._rx: list[tuple[float, bytes]] = []  # (release time, segment)
        self._tx: list[tuple[float, bytes]] = []
        self._rx_clock = self._tx_clock = 0.0
        self._deaf_until = 0.0
        self._pending_fault: SimFault | None = None  # one-shot faults act after their ACK leaves
        firmware.fault_handler = self._on_fault_request
        if endpoint == "pty":
            self._master_fd, self._slave_fd = os.openpty()
            self._set_raw(self._slave_fd)
            os.set_blocking(self._master_fd, False)  # a full pty buffer drops bytes, never blocks
            self.url = os.ttyname(self._slave_fd)
        elif endpoint.startswith("socket://"):
            host, _, port = endpoint[len("socket://") :].rpartition(":")
            self._listener = socket.create_server((host or "127.0.0.1", int(port)))
            self.url = f"socket://{host or '127.0.0.1'}:{self._listener.getsockname()[1]}"
        else:
            raise ValueError(f"endpoint must be socket://HOST:PORT or pty, got {endpoint!r}")

    @staticmethod
    def _set_raw(fd: int) -> None:
        import tty

        tty.setraw(fd)

    # -- lifecycle -------------------------------------------------------------------------
    def start(self) -> BikeServer:
        """Serve in a daemon thread; returns self."""
        self._thread = threading.Thread(target=self.serve_forever, name="simbike", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout: float = 2.0) -> None:
        """Stop serving and close every descriptor."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
        for sock in (self._client, self._listener):
            if sock is not None:
                sock.close()
        for fd in (self._master_fd, self._slave_fd):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._client = self._listener = None
        self._master_fd = self._slave_fd = None

    def __enter__(self) -> BikeServer:
        return self.start()

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    # -- the loop --------------------------------------------------------------------------
    def serve_forever(self) -> None:
        next_tick = time.monotonic() + self.loop_period
        while not self._stop.is_set():
            now = time.monotonic()
            wake = min([next_tick if self.loop_period else now + 0.05] + [t for t, _ in self._rx[:1] + self._tx[:1]])
            readable = [s for s in (self._listener, self._client) if s is not None]
            if self._master_fd is not None:
                readable.append(self._master_fd)
            ready, _, _ = select.select(readable, [], [], max(0.0, min(wake - now, 0.05)))
            now = time.monotonic()
            for item in ready:
                if item is self._listener:
                    self._accept()
                else:
                    self._read(item, now)
            self._release_rx(now)
            self._release_tx(now)
            if self._pending_fault is not None and not self._tx:
                fault, self._pending_fault = self._pending_fault, None
                self._reboot() if fault == SimFault.REBOOT_NOW else self._disconnect()
            if self.loop_period and now >= next_tick:
                self._tick()
                next_tick += self.loop_period
                if now - next_tick > 0.5:  # fell far behind (debugger, overloaded CI): resync
                    next_tick = now + self.loop_period

    _PROBABILITIES = {
        SimFault.DROP_BYTE: "drop_byte", SimFault.FLIP_BYTE: "flip_byte", SimFault.DISCONNECT: "disconnect",
        SimFault.REBOOT: "reboot", SimFault.SLOW_REPLY: "slow_reply", SimFault.SLOW_REPLY_SECONDS: "slow_reply_s",
    }  # fmt: skip

    def _on_fault_request(self, fault: int, value: float) -> bool:
        """SIM_INJECT_FAULT from the host; False refuses it."""
        if fault in (SimFault.REBOOT_NOW, SimFault.DISCONNECT_NOW):
            self._pending_fault = SimFault(fault)
            return True
        name = self._PROBABILITIES.get(fault)  # type: ignore[call-overload]
        limit = 10.0 if fault == SimFault.SLOW_REPLY_SECONDS else 1.0
        if name is None or not 0.0 <= value <= limit:
            return False
        self.faults = replace(self.faults, **{name: float(value)})
        return True

    def _accept(self) -> None:
        assert self._listener is not None
        client, _ = self._listener.accept()
        client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        if self._client is not None:
            self._client.close()  # one host at a time, the newest wins
        self._client = client
        self._rx.clear()
        self._tx.clear()
        self.firmware.decoder.reset()
        if self.telemetry_format == "csv":
            self._queue_tx(time.monotonic(), (TEENSY_HEADER + "\n").encode())

    def _read(self, item: socket.socket | int, now: float) -> None:
        try:
            data = item.recv(4096) if isinstance(item, socket.socket) else os.read(item, 4096)
        except OSError:
            data = b""
        if not data:
            if isinstance(item, socket.socket):
                self._drop_client()
            return
        if now < self._deaf_until:
            return  # rebooting or cable pulled: the bytes fall on the floor
        data = self._corrupt(data)
        start = 0
        while start < len(data):
            end = data.find(b"\x00", start)
            end = len(data) if end < 0 else end + 1
            segment = data[start:end]
            self._rx_clock = max(now, self._rx_clock) + len(segment) * self.byte_time
            self._rx.append((self._rx_clock, segment))
            start = end

    def _drop_client(self) -> None:
        if self._client is not None:
            self._client.close()
            self._client = None
        self._rx.clear()
        self._tx.clear()

    def _corrupt(self, data: bytes) -> bytes:
        plan, rng = self.faults, self._rng
        if not (plan.drop_byte or plan.flip_byte):
            return data
        out = bytearray()
        for byte in data:
            if rng.random() < plan.drop_byte:
                self.counts.dropped_bytes += 1
                continue
            if rng.random() < plan.flip_byte:
                byte ^= 1 << rng.randrange(8)
                self.counts.flipped_bytes += 1
            out.append(byte)
        return bytes(out)

    def _release_rx(self, now: float) -> None:
        while self._rx and self._rx[0][0] <= now:
            _, segment = self._rx.pop(0)
            if segment.endswith(b"\x00") and self._request_fault():
                continue
            replies = self.firmware.receive(segment)
            if segment.endswith(b"\x00") and replies and self._request_fault():
                continue
            if self.telemetry_format == "csv":
                continue  # the existing firmware never answers
            delay = 0.0
            if replies and self._rng.random() < self.faults.slow_reply:
                self.counts.slow_replies += 1
                delay = self.faults.slow_reply_s
            for reply in replies:
                self._queue_tx(now + delay, self._corrupt(reply))

    def _request_fault(self) -> bool:
        """Maybe reboot or drop the link around a request (each with half its planned rate per side)."""
        plan, rng = self.faults, self._rng
        if rng.random() < plan.reboot / 2:
            self._reboot()
            return True
        if rng.random() < plan.disconnect / 2:
            self._disconnect()
            return True
        return False

    def _reboot(self) -> None:
        self.counts.reboots += 1
        notice = self.firmware.boot()
        now = time.monotonic()
        self._rx.clear()
        self._tx.clear()
        self._deaf_until = now + self.faults.reboot_downtime_s
        self._queue_tx(self._deaf_until, notice)

    def _disconnect(self) -> None:
        self.counts.disconnects += 1
        if self._client is not None:
            self._drop_client()
        else:
            self._rx.clear()
            self._tx.clear()
            self._deaf_until = time.monotonic() + self.faults.blackout_s

    def _queue_tx(self, now: float, data: bytes) -> None:
        self._tx_clock = max(now, self._tx_clock) + len(data) * self.byte_time
        self._tx.append((self._tx_clock, data))

    def _release_tx(self, now: float) -> None:
        while self._tx and self._tx[0][0] <= now:
            _, data = self._tx.pop(0)
            if now < self._deaf_until:
                continue
            try:
                if self._client is not None:
                    self._client.sendall(data)
                elif self._master_fd is not None:
                    os.write(self._master_fd, data)
            except OSError:
                self._drop_client()

    def _tick(self) -> None:
        row = self.firmware.tick()
        if row is None or not (self.firmware.telemetry_on or self.telemetry_format == "csv"):
            return
        if self._client is None and self._master_fd is None:
            return
        if sum(len(data) for _, data in self._tx) > _TX_BACKLOG_LIMIT:
            self.counts.dropped_telemetry += 1
            return
        now = time.monotonic()
        if self.telemetry_format == "csv":
            self._queue_tx(now, (format_teensy_row(row) + "\n").encode())
        else:
            self._queue_tx(now, self.firmware.telemetry_frame(row))
