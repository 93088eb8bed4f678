"""The type bytes and refusal codes of the wire protocol (PROTOCOL.md section 4), named for messages and errors."""

from __future__ import annotations

from enum import IntEnum

__all__ = ["MessageType", "NackCode"]


class MessageType(IntEnum):
    """Type byte. 0x01-0x3F host requests, 0x70-0x7F simulator-only requests, 0x80-0xBF replies,
    0xC0-0xFF unsolicited device frames."""

    HELLO = 0x01
    STATUS = 0x02
    STAGE_BEGIN = 0x03
    STAGE_CHUNK = 0x04
    VERIFY = 0x05
    ACTIVATE = 0x06
    ROLLBACK = 0x07
    SET_CONTROLLER = 0x08
    TELEMETRY_CONTROL = 0x09
    PERTURB = 0x0A
    SIM_SET_SPEED = 0x70
    SIM_INJECT_FAULT = 0x71
    ACK = 0x80
    HELLO_REPLY = 0x81
    STATUS_REPLY = 0x82
    STAGE_ACK = 0x84
    VERIFY_REPLY = 0x85
    NACK = 0x8F
    TELEMETRY = 0xC0
    BOOT_NOTICE = 0xC1


class NackCode(IntEnum):
    """Why the device refused a request (the ``detail`` field is code-specific)."""

    BAD_MESSAGE = 1
    SCHEMA_MISMATCH = 2
    NO_TRANSFER = 3
    WRONG_TRANSFER = 4
    OUT_OF_ORDER = 5  # detail: the offset the device expects next
    TOO_LARGE = 6
    INCOMPLETE = 7  # detail: bytes received so far
    CRC_MISMATCH = 8  # detail: CRC-32 the device computed
    INVALID_TABLE = 9
    NOT_VERIFIED = 10
    NO_PREVIOUS = 11
    UNSUPPORTED = 12
