"""The frame codec and message layouts: fixed vectors, random round trips, corrupted frames."""

from __future__ import annotations

import random

import pytest

from device_bridge import messages as m
from device_bridge.errors import CrcError, FrameError, MessageError
from device_bridge.framing import (
    MAX_BODY,
    MAX_ENCODED,
    FrameDecoder,
    cobs_decode,
    cobs_encode,
    crc32,
    decode_frame,
    encode_frame,
)


@pytest.mark.parametrize(
    ("raw", "encoded"),
    [
        (b"", b"\x01"),
        (b"\x00", b"\x01\x01"),
        (b"\x00\x00", b"\x01\x01\x01"),
        (b"\x11\x22\x00\x33", b"\x03\x11\x22\x02\x33"),
        (b"\x11\x22\x33\x44", b"\x05\x11\x22\x33\x44"),
        (b"\x11\x00\x00\x00", b"\x02\x11\x01\x01\x01"),
        (bytes(range(1, 255)), b"\xff" + bytes(range(1, 255)) + b"\x01"),
        (bytes(range(1, 256)), b"\xff" + bytes(range(1, 255)) + b"\x02\xff"),
    ],
)
def test_cobs_matches_the_published_examples(raw: bytes, encoded: bytes) -> None:
    assert cobs_encode(raw) == encoded
    assert cobs_decode(encoded) == raw


def test_cobs_random_round_trips_never_contain_zero() -> None:
    rng = random.Random(1)
    for _ in range(500):
        raw = bytes(rng.choice([0, 0, 1, 255, rng.randrange(256)]) for _ in range(rng.randrange(0, 700)))
        encoded = cobs_encode(raw)
        assert 0 not in encoded
        assert len(encoded) <= len(raw) + 1 + len(raw) // 254
        assert cobs_decode(encoded) == raw


@pytest.mark.parametrize("bad", [b"\x05\x01\x02", b"\x02\x00", b"\x00"])
def test_cobs_decode_rejects_malformed_input(bad: bytes) -> None:
    with pytest.raises(FrameError):
        cobs_decode(bad)


def test_crc32_check_value() -> None:
    assert crc32(b"123456789") == 0xCBF43926  # the CRC-32/ISO-HDLC check value


def test_frames_round_trip_through_the_streaming_decoder_in_random_slices() -> None:
    rng = random.Random(2)
    sent = [(rng.randrange(256), rng.randrange(65536), bytes(rng.randrange(256) for _ in range(rng.randrange(MAX_BODY + 1)))) for _ in range(200)]
    stream = b"".join(encode_frame(*frame) for frame in sent)
    decoder = FrameDecoder()
    got = []
    index = 0
    while index < len(stream):
        step = rng.randrange(1, 40)
        got += decoder.feed(stream[index : index + step])
        index += step
    assert [(f.msg_type, f.seq, f.body) for f in got] == sent
    assert decoder.crc_errors == decoder.framing_errors == 0


def test_every_single_bit_flip_of_a_frame_is_rejected() -> None:
    wire = encode_frame(0x04, 777, bytes(range(40)))
    for position in range(len(wire) - 1):
        for bit in range(8):
            corrupted = bytearray(wire)
            corrupted[position] ^= 1 << bit
            frames = FrameDecoder().feed(bytes(corrupted))
            assert not frames, f"flip at byte {position} bit {bit} passed as {frames}"


def test_decode_frame_raises_typed_errors() -> None:
    wire = bytearray(encode_frame(0x02, 1, b"abc"))
    wire[2] ^= 0x01
    with pytest.raises(CrcError):
        decode_frame(bytes(wire))
    with pytest.raises(FrameError):
        decode_frame(cobs_encode(b"\x01\x02") + b"\x00")
    with pytest.raises(FrameError):
        encode_frame(1, 1, bytes(MAX_BODY + 1))


def test_decoder_recovers_after_garbage_and_an_overlong_run() -> None:
    good = encode_frame(0x81, 9, b"hello")
    decoder = FrameDecoder()
    frames = decoder.feed(b"\x07garbage\x00" + b"\x01" * (MAX_ENCODED + 50) + b"\x00" + good)
    assert [(f.msg_type, f.seq, f.body) for f in frames] == [(0x81, 9, b"hello")]
    assert decoder.overflows == 1 and decoder.framing_errors + decoder.crc_errors == 1


MESSAGES = [
    m.Hello(),
    m.HelloReply(1, 1, 256, 240, 0xDEADBEEF, "simbike-1.0"),
    m.StatusRequest(),
    m.StatusReply(7, 1, 0x12345678, 200, 0x9ABCDEF0, 12, 3, 1, 0x4321, 123456),
    m.StageBegin(0xBEEF, 200, 5600, 0xCAFEBABE),
    m.StageChunk(0xBEEF, 5360, bytes(range(240))),
    m.StageAck(0xBEEF, 5600),
    m.Verify(0xBEEF),
    m.VerifyReply(0xBEEF, 5600, 0xCAFEBABE, 1),
    m.Activate(0xBEEF, 0xCAFEBABE),
    m.Rollback(),
    m.SetController(1),
    m.TelemetryControl(1),
    m.Perturb(2, 1.5, 1.25, 10.0),
    m.SimSetSpeed(3.5),
    m.SimInjectFault(3, 0.25),
    m.Ack(0x06, 0xCAFEBABE),
    m.Nack(0x04, 5, 480),
    m.Telemetry(99, tuple(float(k) / 4 for k in range(13))),
    m.BootNotice(42),
]


@pytest.mark.parametrize("message", MESSAGES, ids=lambda msg: type(msg).__name__)
def test_every_message_round_trips(message: m.Message) -> None:
    frame = decode_frame(m.encode_message(message, 4242))
    assert frame.msg_type == message.TYPE and frame.seq == 4242
    assert m.decode_message(frame) == message


def test_message_errors_are_typed() -> None:
    with pytest.raises(MessageError):
        m.unpack_body(m.MessageType.STAGE_BEGIN, b"\x00" * 11)
    with pytest.raises(MessageError):
        m.unpack_body(0x3F, b"")
    with pytest.raises(MessageError):
        m.pack_body(m.StageChunk(1, 0, bytes(m.CHUNK_DATA_MAX + 1)))
    with pytest.raises(MessageError):
        m.pack_body(m.StageBegin(70000, 1, 28, 0))
