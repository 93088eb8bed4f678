"""Frame layer of the RefBike wire protocol: COBS framing around a packet that ends in a CRC-32.

No I/O here. See ``device_bridge/PROTOCOL.md`` section 2 for the byte layout::

    wire   = COBS(packet) 0x00
    packet = major:u8 type:u8 seq:u16le body[0..MAX_BODY] crc32:u32le
    crc32  = binascii.crc32(major|type|seq|body)    (CRC-32/ISO-HDLC, as zlib)
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass

from device_bridge.errors import CrcError, FrameError

__all__ = [
    "PROTOCOL_MAJOR",
    "HEADER_SIZE",
    "CRC_SIZE",
    "MAX_BODY",
    "MAX_PACKET",
    "MAX_ENCODED",
    "Frame",
    "crc32",
    "cobs_encode",
    "cobs_decode",
    "encode_frame",
    "decode_packet",
    "decode_frame",
    "FrameDecoder",
]

PROTOCOL_MAJOR = 1
HEADER_SIZE = 4
CRC_SIZE = 4
MAX_BODY = 250
MAX_PACKET = HEADER_SIZE + MAX_BODY + CRC_SIZE
# COBS adds one byte per started 254-byte block; the trailing delimiter is not counted here.
MAX_ENCODED = MAX_PACKET + (MAX_PACKET + 253) // 254

_HEADER = struct.Struct("<BBH")
_CRC = struct.Struct("<I")


@dataclass(frozen=True)
class Frame:
    """One decoded frame.

    Attributes
    ----------
    msg_type : int
        Message type byte (see ``device_bridge.messages.MessageType``).
    seq : int
        Sequence number, 0..65535. Replies echo the request's number.
    body : bytes
        Message body, at most ``MAX_BODY`` bytes.
    """

    msg_type: int
    seq: int
    body: bytes


def crc32(data: bytes) -> int:
    """CRC-32/ISO-HDLC of ``data`` (poly 0x04C11DB7 reflected, init and xorout 0xFFFFFFFF)."""
    return binascii.crc32(data) & 0xFFFFFFFF


def cobs_encode(data: bytes) -> bytes:
    """Consistent Overhead Byte Stuffing: the result contains no zero byte.

    Parameters
    ----------
    data : bytes
        Any bytes.

    Returns
    -------
    bytes
        ``len(data) + 1 + len(data) // 254`` bytes at most, without the 0x00 delimiter.
    """
    out = bytearray()
    block = bytearray()
    for byte in data:
        if byte == 0:
            out.append(len(block) + 1)
            out += block
            block.clear()
        else:
            block.append(byte)
            if len(block) == 254:
                out.append(255)
                out += block
                block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(encoded: bytes) -> bytes:
    """Invert ``cobs_encode``.

    Raises
    ------
    FrameError
        If ``encoded`` contains a zero byte or a code byte points past its end.
    """
    out = bytearray()
    index = 0
    length = len(encoded)
    while index < length:
        code = encoded[index]
        if code == 0:
            raise FrameError("zero byte inside a COBS frame")
        end = index + code
        if end > length:
            raise FrameError("COBS code byte points past the end of the frame")
        block = encoded[index + 1 : end]
        if 0 in block:
            raise FrameError("zero byte inside a COBS frame")
        out += block
        index = end
        if code != 255 and index < length:
            out.append(0)
    return bytes(out)


def encode_frame(msg_type: int, seq: int, body: bytes = b"") -> bytes:
    """Build the wire bytes of one frame, delimiter included.

    Raises
    ------
    FrameError
        If ``body`` is longer than ``MAX_BODY`` or a header field is out of range.
    """
    if len(body) > MAX_BODY:
        raise FrameError(f"body of {len(body)} bytes exceeds MAX_BODY={MAX_BODY}")
    if not (0 <= msg_type <= 0xFF and 0 <= seq <= 0xFFFF):
        raise FrameError(f"header out of range: type={msg_type} seq={seq}")
    packet = _HEADER.pack(PROTOCOL_MAJOR, msg_type, seq) + bytes(body)
    packet += _CRC.pack(crc32(packet))
    return cobs_encode(packet) + b"\x00"


def decode_packet(encoded: bytes) -> Frame:
    """Decode one COBS-encoded packet (without its 0x00 delimiter) and check it.

    Raises
    ------
    FrameError
        Bad COBS, wrong size or unknown protocol major.
    CrcError
        The checksum does not match.
    """
    if len(encoded) > MAX_ENCODED:
        raise FrameError(f"frame of {len(encoded)} encoded bytes exceeds {MAX_ENCODED}")
    packet = cobs_decode(encoded)
    if len(packet) < HEADER_SIZE + CRC_SIZE:
        raise FrameError(f"packet of {len(packet)} bytes is shorter than header and CRC")
    if len(packet) > MAX_PACKET:
        raise FrameError(f"packet of {len(packet)} bytes exceeds {MAX_PACKET}")
    (expected,) = _CRC.unpack_from(packet, len(packet) - CRC_SIZE)
    if crc32(packet[:-CRC_SIZE]) != expected:
        raise CrcError("frame CRC-32 mismatch")
    major, msg_type, seq = _HEADER.unpack_from(packet)
    if major != PROTOCOL_MAJOR:
        raise FrameError(f"protocol major {major}, this codec speaks {PROTOCOL_MAJOR}")
    return Frame(msg_type, seq, packet[HEADER_SIZE:-CRC_SIZE])


def decode_frame(wire: bytes) -> Frame:
    """Decode exactly one frame given with its trailing 0x00 delimiter (or without it)."""
    if wire.endswith(b"\x00"):
        wire = wire[:-1]
    return decode_packet(wire)


class FrameDecoder:
    """Streaming decoder: feed it bytes as they arrive, get whole frames back.

    Corrupted frames are dropped and counted (the sender retries); an over-long run of bytes
    without a delimiter is discarded up to the next delimiter, so one lost 0x00 costs at most
    two frames.

    Attributes
    ----------
    frames_ok : int
        Frames returned so far.
    crc_errors, framing_errors, overflows : int
        Frames dropped, by reason.
    """

    def __init__(self) -> None:
        self._buffer = bytearray()
        self._overflowed = False
        self.frames_ok = 0
        self.crc_errors = 0
        self.framing_errors = 0
        self.overflows = 0

    def reset(self) -> None:
        """Forget any partial frame (after a reconnect)."""
        self._buffer.clear()
        self._overflowed = False

    def feed(self, data: bytes) -> list[Frame]:
        """Consume ``data``; return the frames it completed, in order."""
        frames: list[Frame] = []
        start = 0
        while True:
            end = data.find(b"\x00", start)
            if end < 0:
                self._append(data[start:])
                return frames
            self._append(data[start:end])
            frame = self._finish()
            if frame is not None:
                frames.append(frame)
            start = end + 1

    def _append(self, chunk: bytes) -> None:
        if self._overflowed:
            return
        self._buffer += chunk
        if len(self._buffer) > MAX_ENCODED:
            self._overflowed = True
            self._buffer.clear()

    def _finish(self) -> Frame | None:
        if self._overflowed:
            self._overflowed = False
            self.overflows += 1
            return None
        if not self._buffer:
            return None
        encoded = bytes(self._buffer)
        self._buffer.clear()
        try:
            frame = decode_packet(encoded)
        except CrcError:
            self.crc_errors += 1
            return None
        except FrameError:
            self.framing_errors += 1
            return None
        self.frames_ok += 1
        return frame
