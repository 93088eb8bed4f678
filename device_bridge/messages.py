"""Message bodies of the RefBike wire protocol (PROTOCOL.md section 4). No I/O.

Every message is a frozen dataclass with a ``TYPE`` byte; ``pack_body``/``unpack_body`` convert
between a message and the body bytes of a frame. All integers and floats are little-endian.
"""

from __future__ import annotations

import struct
from dataclasses import astuple, dataclass, fields
from enum import IntEnum
from typing import ClassVar

from device_bridge.codes import MessageType, NackCode
from device_bridge.errors import MessageError
from device_bridge.framing import MAX_BODY, Frame, encode_frame
from refbike.trials.recording import TEENSY_COLUMNS

__all__ = [
    "PROTOCOL_VERSION",
    "CHUNK_DATA_MAX",
    "TELEMETRY_COLUMNS",
    "MessageType",
    "NackCode",
    "ControllerMode",
    "PerturbationKind",
    "StagingState",
    "Message",
    "Hello",
    "HelloReply",
    "StatusRequest",
    "StatusReply",
    "StageBegin",
    "StageChunk",
    "StageAck",
    "Verify",
    "VerifyReply",
    "Activate",
    "Rollback",
    "SetController",
    "TelemetryControl",
    "Perturb",
    "SimSetSpeed",
    "SimFault",
    "SimInjectFault",
    "Ack",
    "Nack",
    "Telemetry",
    "BootNotice",
    "pack_body",
    "unpack_body",
    "encode_message",
    "decode_message",
]

PROTOCOL_VERSION = 1
"""Version of the message set (PROTOCOL.md); exchanged in HELLO. The frame layout has its own
major (``framing.PROTOCOL_MAJOR``) in every frame."""
CHUNK_DATA_MAX = 240
"""Largest table-image slice in one STAGE_CHUNK, bytes."""

TELEMETRY_COLUMNS = TEENSY_COLUMNS
"""The Teensy log columns, in order (SI units, radians, N m, m/s^2); a TELEMETRY frame carries one
row of them (the log format's home is ``refbike.trials``)."""


class ControllerMode(IntEnum):
    """What drives the fork: SIL only (table off) or the active gain table (table on)."""

    SIL = 0
    TABLE = 1


class PerturbationKind(IntEnum):
    """Simulated-bike perturbations (real firmware answers UNSUPPORTED)."""

    IMPULSE = 1  # lean torque pulse: amplitude N m, duration s
    SINE = 2  # hand torque sine: amplitude N m, frequency Hz, duration s


class StagingState(IntEnum):
    """Progress of the staging slot."""

    EMPTY = 0
    RECEIVING = 1
    COMPLETE = 2
    VERIFIED = 3


@dataclass(frozen=True)
class Message:
    """Base class: fixed fields packed with ``FORMAT``; subclasses with a tail override."""

    TYPE: ClassVar[MessageType]
    FORMAT: ClassVar[str] = "<"

    def pack(self) -> bytes:
        return struct.pack(self.FORMAT, *astuple(self))

    @classmethod
    def unpack(cls, body: bytes) -> Message:
        size = struct.calcsize(cls.FORMAT)
        if len(body) != size:
            raise MessageError(f"{cls.__name__} body has {len(body)} bytes, expected {size}")
        return cls(*struct.unpack(cls.FORMAT, body))


@dataclass(frozen=True)
class Hello(Message):
    """Host opens a session and states what it speaks."""

    TYPE = MessageType.HELLO
    FORMAT = "<BH"
    protocol_version: int = PROTOCOL_VERSION
    table_schema_id: int = 1


@dataclass(frozen=True)
class HelloReply(Message):
    """Device identity and limits; ``firmware_version`` is UTF-8 text (tail, up to 64 bytes)."""

    TYPE = MessageType.HELLO_REPLY
    FORMAT = "<BHHHI"
    protocol_version: int
    table_schema_id: int
    max_rows: int
    chunk_data_max: int
    boot_id: int
    firmware_version: str = ""

    def pack(self) -> bytes:
        head = struct.pack(self.FORMAT, *astuple(self)[:-1])
        return head + self.firmware_version.encode("utf-8")[:64]

    @classmethod
    def unpack(cls, body: bytes) -> HelloReply:
        size = struct.calcsize(cls.FORMAT)
        if len(body) < size:
            raise MessageError(f"HelloReply body has {len(body)} bytes, expected >= {size}")
        version = body[size:].decode("utf-8", errors="replace")
        return cls(*struct.unpack_from(cls.FORMAT, body), firmware_version=version)


@dataclass(frozen=True)
class StatusRequest(Message):
    TYPE = MessageType.STATUS


@dataclass(frozen=True)
class StatusReply(Message):
    """Which tables the device holds and what it runs."""

    TYPE = MessageType.STATUS_REPLY
    FORMAT = "<IBIHIHBBHI"
    boot_id: int
    controller_mode: int
    active_crc: int  # 0 with active_rows 0: no table
    active_rows: int
    previous_crc: int
    previous_rows: int
    staging_state: int
    telemetry_on: int
    transfer_id: int
    loop_count: int


@dataclass(frozen=True)
class StageBegin(Message):
    """Open a transfer into the staging slot (discarding anything staged before)."""

    TYPE = MessageType.STAGE_BEGIN
    FORMAT = "<HHII"
    transfer_id: int
    n_rows: int
    total_bytes: int
    image_crc: int


@dataclass(frozen=True)
class StageChunk(Message):
    """One slice of the image at ``offset``; slices must arrive in order (resends are fine)."""

    TYPE = MessageType.STAGE_CHUNK
    FORMAT = "<HI"
    transfer_id: int
    offset: int
    data: bytes = b""

    def pack(self) -> bytes:
        if len(self.data) > CHUNK_DATA_MAX:
            raise MessageError(f"chunk of {len(self.data)} bytes exceeds {CHUNK_DATA_MAX}")
        return struct.pack(self.FORMAT, self.transfer_id, self.offset) + bytes(self.data)

    @classmethod
    def unpack(cls, body: bytes) -> StageChunk:
        size = struct.calcsize(cls.FORMAT)
        if len(body) < size or len(body) > size + CHUNK_DATA_MAX:
            raise MessageError(f"StageChunk body has {len(body)} bytes")
        return cls(*struct.unpack_from(cls.FORMAT, body), data=bytes(body[size:]))


@dataclass(frozen=True)
class StageAck(Message):
    """Reply to STAGE_BEGIN and STAGE_CHUNK: bytes the device holds contiguously so far."""

    TYPE = MessageType.STAGE_ACK
    FORMAT = "<HI"
    transfer_id: int
    received_bytes: int


@dataclass(frozen=True)
class Verify(Message):
    """Ask for the read-back CRC of the staged image; marks it verified if whole and valid."""

    TYPE = MessageType.VERIFY
    FORMAT = "<H"
    transfer_id: int


@dataclass(frozen=True)
class VerifyReply(Message):
    TYPE = MessageType.VERIFY_REPLY
    FORMAT = "<HIIB"
    transfer_id: int
    received_bytes: int
    computed_crc: int  # CRC-32 over the bytes the device holds
    verified: int  # 1: whole, CRC equals STAGE_BEGIN's, content valid


@dataclass(frozen=True)
class Activate(Message):
    """Swap the verified staged table in atomically; ``image_crc`` must match once more."""

    TYPE = MessageType.ACTIVATE
    FORMAT = "<HI"
    transfer_id: int
    image_crc: int


@dataclass(frozen=True)
class Rollback(Message):
    """Swap the previous table back in (the current one becomes the previous)."""

    TYPE = MessageType.ROLLBACK


@dataclass(frozen=True)
class SetController(Message):
    TYPE = MessageType.SET_CONTROLLER
    FORMAT = "<B"
    mode: int


@dataclass(frozen=True)
class TelemetryControl(Message):
    TYPE = MessageType.TELEMETRY_CONTROL
    FORMAT = "<B"
    enabled: int


@dataclass(frozen=True)
class Perturb(Message):
    """Apply a perturbation (``PerturbationKind``); units in the kind's comment."""

    TYPE = MessageType.PERTURB
    FORMAT = "<Bfff"
    kind: int
    amplitude: float
    frequency: float
    duration: float


@dataclass(frozen=True)
class SimSetSpeed(Message):
    """Simulator only: treadmill (true) speed, m/s."""

    TYPE = MessageType.SIM_SET_SPEED
    FORMAT = "<f"
    speed: float


class SimFault(IntEnum):
    """What SIM_INJECT_FAULT does: act once now, or set a per-byte / per-request probability."""

    REBOOT_NOW = 1
    DISCONNECT_NOW = 2
    DROP_BYTE = 3
    FLIP_BYTE = 4
    DISCONNECT = 5
    REBOOT = 6
    SLOW_REPLY = 7
    SLOW_REPLY_SECONDS = 8


@dataclass(frozen=True)
class SimInjectFault(Message):
    """Simulator only: inject a fault (``SimFault``); ``value`` is the probability or seconds."""

    TYPE = MessageType.SIM_INJECT_FAULT
    FORMAT = "<Bf"
    fault: int
    value: float = 0.0


@dataclass(frozen=True)
class Ack(Message):
    """Generic success; ``value`` is request-specific (ACTIVATE/ROLLBACK: the active CRC)."""

    TYPE = MessageType.ACK
    FORMAT = "<BI"
    request_type: int
    value: int = 0


@dataclass(frozen=True)
class Nack(Message):
    TYPE = MessageType.NACK
    FORMAT = "<BBI"
    request_type: int
    code: int
    detail: int = 0


@dataclass(frozen=True)
class Telemetry(Message):
    """One 100 Hz loop: loop counter then the 13 Teensy columns as float32."""

    TYPE = MessageType.TELEMETRY
    FORMAT = "<I13f"
    loop_count: int
    values: tuple[float, ...] = ()

    def pack(self) -> bytes:
        return struct.pack(self.FORMAT, self.loop_count, *self.values)

    @classmethod
    def unpack(cls, body: bytes) -> Telemetry:
        if len(body) != struct.calcsize(cls.FORMAT):
            raise MessageError(f"Telemetry body has {len(body)} bytes")
        loop_count, *values = struct.unpack(cls.FORMAT, body)
        return cls(loop_count, tuple(values))


@dataclass(frozen=True)
class BootNotice(Message):
    """Sent once after every (re)boot."""

    TYPE = MessageType.BOOT_NOTICE
    FORMAT = "<I"
    boot_id: int


_BY_TYPE: dict[int, type[Message]] = {
    cls.TYPE: cls
    for cls in (
        Hello, HelloReply, StatusRequest, StatusReply, StageBegin, StageChunk, StageAck, Verify,
        VerifyReply, Activate, Rollback, SetController, TelemetryControl, Perturb, SimSetSpeed,
        SimInjectFault,
        Ack, Nack, Telemetry, BootNotice,
    )
}  # fmt: skip


def pack_body(message: Message) -> bytes:
    """Body bytes of ``message``; raises ``MessageError`` if a field is out of range."""
    try:
        body = message.pack()
    except struct.error as exc:
        raise MessageError(f"cannot pack {message!r}: {exc}") from exc
    if len(body) > MAX_BODY:
        raise MessageError(f"{type(message).__name__} body exceeds {MAX_BODY} bytes")
    return body


def unpack_body(msg_type: int, body: bytes) -> Message:
    """Parse a body of type ``msg_type``; raises ``MessageError`` for unknown types or layouts."""
    cls = _BY_TYPE.get(msg_type)
    if cls is None:
        raise MessageError(f"unknown message type 0x{msg_type:02x}")
    if not fields(cls) and body:
        raise MessageError(f"{cls.__name__} takes no body, got {len(body)} bytes")
    return cls.unpack(body)


def encode_message(message: Message, seq: int) -> bytes:
    """Wire bytes of ``message`` with sequence number ``seq``, delimiter included."""
    return encode_frame(int(message.TYPE), seq, pack_body(message))


def decode_message(frame: Frame) -> Message:
    """The message carried by ``frame``."""
    return unpack_body(frame.msg_type, frame.body)
