"""Request/reply transport over any pyserial URL: a real port, a pty, ``socket://``, ``loop://``.

One request is outstanding at a time. Each attempt has a monotonic deadline of
``reply_timeout`` plus the time the request and its reply need on the wire at ``baudrate``; a
lost, corrupted or late reply is retried with the *same* sequence number (the device answers a
repeated number from its reply cache instead of executing twice), at most ``retries`` times.
A port that closes under us is reopened at most ``reconnect_attempts`` times per request.
Unsolicited frames (telemetry, boot notices) are handed to ``on_unsolicited`` as they pass.
"""

from __future__ import annotations

import random
import threading
import time
from collections.abc import Callable, Container
from dataclasses import dataclass, field
from typing import Any, TypeVar

import serial

from device_bridge.errors import DeviceNack, LinkLost, LinkTimeout, MessageError
from device_bridge.framing import Frame, FrameDecoder
from device_bridge.messages import (
    BootNotice,
    Message,
    MessageType,
    Nack,
    decode_message,
    encode_message,
)
from device_bridge.url_policy import UrlPolicy, open_serial

__all__ = ["LinkStatistics", "SerialTransport", "wire_time"]

M = TypeVar("M", bound=Message)
_REPLY_OVERHEAD_BYTES = 32  # a reply's frame; replies are short
_UNSOLICITED_FIRST = 0xC0
_READ_SLICE_S = 0.004  # longest blocking read; bounds how far a deadline can be overshot


def wire_time(n_bytes: int, baudrate: float | None) -> float:
    """Seconds ``n_bytes`` need on an 8N1 line (10 bits a byte); 0 when ``baudrate`` is None."""
    return 0.0 if not baudrate else 10.0 * n_bytes / baudrate


@dataclass
class LinkStatistics:
    """Counters of one transport (they only grow)."""

    requests: int = 0
    retries: int = 0
    timeouts: int = 0
    reconnects: int = 0
    stale_replies: int = 0
    bytes_sent: int = 0
    bytes_received: int = 0
    boot_notices: list[int] = field(default_factory=list)


class SerialTransport:
    """Frames over a pyserial URL with deadlines, bounded retries and reconnects.

    Parameters
    ----------
    url : str
        A pyserial URL the ``policy`` allows: ``/dev/ttyACM0``, ``/dev/pts/5``,
        ``socket://127.0.0.1:5555``, ``loop://`` (tests only).
    baudrate : float or None
        Line rate, bit/s; also used to stretch deadlines by the wire time. None: no stretch.
    reply_timeout : float
        Time allowed for the device to answer, s, on top of the wire time.
    retries : int
        Resends of one request after a missing or corrupted reply.
    reconnect_attempts : int
        Reopenings of a lost port allowed per request.
    reconnect_delay : float
        Pause before each reopening, s.
    on_unsolicited : callable, optional
        Called with each unsolicited ``Message`` (``Telemetry``, ``BootNotice``), from the thread
        that is reading.
    policy : UrlPolicy, optional
        The URLs that may be opened (checked at every open); default the process's
        (:func:`device_bridge.url_policy.active_policy`).
    """

    def __init__(
        self,
        url: str,
        *,
        baudrate: float | None = 115200,
        reply_timeout: float = 0.25,
        retries: int = 4,
        reconnect_attempts: int = 3,
        reconnect_delay: float = 0.05,
        on_unsolicited: Callable[[Message], Any] | None = None,
        policy: UrlPolicy | None = None,
    ) -> None:
        self.url = url
        self.policy = policy
        self.baudrate = baudrate
        self.reply_timeout = reply_timeout
        self.retries = retries
        self.reconnect_attempts = reconnect_attempts
        self.reconnect_delay = reconnect_delay
        self.on_unsolicited = on_unsolicited
        self.stats = LinkStatistics()
        self.decoder = FrameDecoder()
        self._port: Any = None
        self._was_open = False  # a later open() is a reconnect
        self._seq = random.randrange(0x10000)
        self._lock = threading.RLock()

    # -- lifecycle -------------------------------------------------------------------------
    def open(self) -> SerialTransport:
        """Open the port (idempotent).

        Raises ``DeviceUrlRefused`` if the policy refuses the URL, ``LinkLost`` if it cannot be opened.
        """
        with self._lock:
            if self._port is None:
                kwargs: dict[str, Any] = {"timeout": _READ_SLICE_S, "write_timeout": 2.0}
                if self.baudrate:
                    kwargs["baudrate"] = int(self.baudrate)
                self._port = open_serial(self.url, self.policy, **kwargs)
                self.decoder.reset()
                self._was_open = True
        return self

    def close(self) -> None:
        """Close the port; a later request reopens it."""
        with self._lock:
            port, self._port = self._port, None
            if port is not None:
                try:
                    port.close()
                except (serial.SerialException, OSError):
                    pass

    def _drop_lost_port(self) -> None:
        """Forget a port whose link died. pyserial's ``socket://`` close() sleeps 0.3 s "to give
        the server time"; a dead connection needs no courtesy, so close its socket directly."""
        port, self._port = self._port, None
        if port is None:
            return
        sock = getattr(port, "_socket", None)
        try:
            if sock is not None:
                sock.close()
                port._socket = None
                port.is_open = False
            else:
                port.close()
        except (serial.SerialException, OSError):
            pass

    def __enter__(self) -> SerialTransport:
        return self.open()

    def __exit__(self, *exc_info: Any) -> None:
        self.close()

    @property
    def lock(self) -> threading.RLock:
        """Held for a whole exchange (e.g. a push) so a telemetry poller cannot eat its replies."""
        return self._lock

    @property
    def is_open(self) -> bool:
        return self._port is not None

    # -- requests --------------------------------------------------------------------------
    def next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFFFF
        return self._seq

    def request(self, message: Message, expect: type[M] | tuple[type[M], ...]) -> M:
        """Send ``message`` and return its reply.

        Raises
        ------
        DeviceNack
            The device refused the request (not retried: the device has decided).
        MessageError
            The reply is of an unexpected type.
        LinkTimeout
            No valid reply after ``retries`` resends.
        LinkLost
            The port could not be reopened.
        """
        with self._lock:
            self.stats.requests += 1
            seq = self.next_seq()
            wire = encode_message(message, seq)
            reconnects_left = self.reconnect_attempts
            for attempt in range(self.retries + 1):
                if attempt:
                    self.stats.retries += 1
                try:
                    self._ensure_open(reconnects_left)
                    self._write(wire)
                    deadline = time.monotonic() + self.reply_timeout + wire_time(
                        len(wire) + _REPLY_OVERHEAD_BYTES, self.baudrate
                    )
                    got = self._await_reply({seq}, deadline)
                except (serial.SerialException, OSError):
                    self._drop_lost_port()
                    reconnects_left -= 1
                    if reconnects_left < 0:
                        raise LinkLost(f"{self.url} closed and could not be reopened") from None
                    continue
                if got is None:
                    self.stats.timeouts += 1
                    continue
                reply = got[1]
                if isinstance(reply, Nack):
                    raise DeviceNack(reply.request_type, reply.code, reply.detail)
                if not isinstance(reply, expect):
                    raise MessageError(f"{type(message).__name__} answered by {reply!r}")
                return reply
            raise LinkTimeout(
                f"no reply to {type(message).__name__} from {self.url} after "
                f"{self.retries + 1} attempts"
            )

    def submit(self, message: Message) -> int:
        """Send one request of a pipeline without waiting; return its sequence number.

        Raises ``LinkLost`` (after closing the port) if the write fails; the next call reopens.
        """
        with self._lock:
            self._ensure_open(self.reconnect_attempts)
            seq = self.next_seq()
            self.stats.requests += 1
            try:
                self._write(encode_message(message, seq))
            except (serial.SerialException, OSError) as exc:
                self._drop_lost_port()
                raise LinkLost(f"{self.url}: write failed: {exc}") from exc
            return seq

    def collect(self, seqs: Container[int], deadline: float) -> tuple[int, Message] | None:
        """Wait until ``deadline`` (monotonic s) for a reply to one of ``seqs``.

        Returns ``(seq, message)`` (a ``Nack`` is returned, not raised), or None on timeout.
        Raises ``LinkLost`` (after closing the port) if the port fails.
        """
        with self._lock:
            try:
                self._ensure_open(self.reconnect_attempts)
                got = self._await_reply(seqs, deadline)
            except (serial.SerialException, OSError) as exc:
                self._drop_lost_port()
                raise LinkLost(f"{self.url}: read failed: {exc}") from exc
            if got is None:
                self.stats.timeouts += 1
            return got

    def reply_deadline(self, n_bytes: int) -> float:
        """Monotonic deadline for a reply to requests totalling ``n_bytes`` sent now."""
        return time.monotonic() + self.reply_timeout + wire_time(n_bytes + _REPLY_OVERHEAD_BYTES, self.baudrate)

    def send(self, message: Message) -> None:
        """Send without waiting for a reply (e.g. to legacy firmware that never answers)."""
        with self._lock:
            self._ensure_open(self.reconnect_attempts)
            self._write(encode_message(message, self.next_seq()))

    def poll(self, duration: float) -> None:
        """Read for ``duration`` seconds, dispatching unsolicited frames; replies are dropped."""
        deadline = time.monotonic() + duration
        with self._lock:
            try:
                self._ensure_open(self.reconnect_attempts)
                self._await_reply(None, deadline)
            except (serial.SerialException, OSError) as exc:
                self._drop_lost_port()
                raise LinkLost(f"{self.url} closed while polling: {exc}") from exc

    # -- internals -------------------------------------------------------------------------
    def _ensure_open(self, reconnects_left: int) -> None:
        if self._port is not None:
            return
        for attempt in range(max(reconnects_left, 0) + 1):
            try:
                reopening = self._was_open
                self.open()
                if reopening:
                    self.stats.reconnects += 1
                return
            except LinkLost:
                if attempt >= reconnects_left:
                    raise
                time.sleep(self.reconnect_delay)

    def _write(self, wire: bytes) -> None:
        self._port.write(wire)
        self.stats.bytes_sent += len(wire)

    def _await_reply(self, seqs: Container[int] | None, deadline: float) -> tuple[int, Message] | None:
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            port = self._port
            waiting = port.in_waiting
            data = port.read(max(1, min(waiting, 4096)))
            if not data:
                continue
            self.stats.bytes_received += len(data)
            for frame in self.decoder.feed(data):
                reply = self._dispatch(frame, seqs)
                if reply is not None:
                    return frame.seq, reply

    def _dispatch(self, frame: Frame, seqs: Container[int] | None) -> Message | None:
        try:
            message = decode_message(frame)
        except MessageError:
            return None
        if frame.msg_type >= _UNSOLICITED_FIRST:
            if isinstance(message, BootNotice):
                self.stats.boot_notices.append(message.boot_id)
            if self.on_unsolicited is not None:
                self.on_unsolicited(message)
            return None
        if seqs is None or frame.seq not in seqs or frame.msg_type < MessageType.ACK:
            self.stats.stale_replies += 1
            return None
        return message
