"""Test vectors for the firmware reference code, produced by this package's codec.

``python -m device_bridge.vectors OUT.txt`` writes them; ``device_bridge/firmware/test`` reads
them with g++ on the host. Line format (hex is lowercase, ``-`` stands for no bytes)::

    crc32  DATA CRC                  CRC-32 of DATA (8 hex digits)
    cobs   RAW ENCODED               COBS encoding without delimiter
    frame  WIRE TYPE SEQ BODY        WIRE (delimiter included) decodes to TYPE SEQ BODY
    reject WIRE REASON               the decoder drops WIRE (REASON: crc, cobs, short, major)
    table  N CRC IMAGE               a gain table image of N rows and its CRC-32
    push   WIRE                      host frames of a push of the last table, in order
    interp V F1 F2 F3 F4 G1 G2       gains of the last table at measured speed V (m/s)
    torque V X1 X2 X3 X4 THAND TFORK fork torque (N m) of the last table
    store  OP ARGS... EXPECT         a table-store step (see firmware/test/test_firmware.cpp)
    ctable N CRC IMAGE               a compensated (schema 2) image of N rows and its CRC-32
    command VM X1 X2 X3 X4 THAND LIMIT T
                                     the firmware law's command (N m) of the last compensated
                                     table, to be matched to 1e-9 (``DeviceImage.fork_torque``)
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from device_bridge.framing import PROTOCOL_MAJOR, cobs_encode, crc32, encode_frame
from device_bridge.messages import (
    Activate,
    Hello,
    StageBegin,
    StageChunk,
    StatusRequest,
    Verify,
    encode_message,
)
from device_bridge.table import DeviceImage

__all__ = ["generate_vectors", "vector_table", "vector_compensated_table", "command_probes", "write_vectors"]


def _hex(data: bytes) -> str:
    return data.hex() if data else "-"


def vector_table(n_rows: int = 12, seed: int = 4) -> DeviceImage:
    """A deterministic table resembling model-matching gains (N m/rad, N m s/rad)."""
    rng = np.random.default_rng(seed)
    speeds = np.linspace(1.0, 6.5, n_rows)
    F = np.column_stack([-30 + 4 * speeds, 10 - speeds, -5 / speeds, rng.normal(0, 0.5, n_rows)])
    G = np.column_stack([rng.normal(0, 0.1, n_rows), 0.8 + 0.02 * speeds])
    return DeviceImage(speeds, F, G)


def vector_compensated_table(n_rows: int = 10, seed: int = 5) -> DeviceImage:
    """A deterministic compensated table: every entry of the block away from its identity."""
    plain = vector_table(n_rows, seed)
    return DeviceImage.with_compensation(plain.speeds, plain.F, plain.G, fork_encoder_scale=0.82, lean_rate_gyro_scale=1.05,
                                       speed_slope=1.062, speed_offset=-0.12, motor_torque_gain=0.9,
                                       steer_viscous_friction=0.3, coulomb_tau=0.2, coulomb_width=0.05)


def command_probes(seed: int = 13) -> list[tuple[float, tuple[float, float, float, float], float, float]]:
    """``(v_m, measured state, hand torque, motor limit)`` probes: both ends, between rows, the
    tanh's linear and saturated ranges, and a clipped command."""
    rng = np.random.default_rng(seed)
    out = []
    for v in (0.3, 1.0, 1.234, 2.9, 4.4, 6.2, 7.5, 12.0):
        for rate in (0.0, 0.01, -0.04, 0.3, -2.0):
            x = (float(rng.normal(0, 0.05)), float(rng.normal(0, 0.05)), float(rng.normal(0, 0.5)), rate)
            out.append((v, x, float(rng.normal(0, 1)), 1e9))
    out.append((3.0, (0.3, 0.2, 2.0, 5.0), 3.0, 5.0))
    out.append((3.0, (-0.3, -0.2, -2.0, -5.0), -3.0, 5.0))
    return out


def _frame_vectors() -> Iterator[str]:
    bodies = [b"", b"\x00", b"\x00" * 7, bytes(range(1, 251)), bytes(range(256))[:250], b"\x11\x00\x22\x00\x00"]
    for index, body in enumerate(bodies):
        seq = (index * 7919) & 0xFFFF
        wire = encode_frame(0x80 + index, seq, body)
        yield f"frame {wire.hex()} {0x80 + index} {seq} {_hex(body)}"
    good = encode_frame(0x02, 513, b"\x01\x02\x03")
    flipped = bytearray(good)
    flipped[3] ^= 0x10
    yield f"reject {bytes(flipped).hex()} crc"
    header = bytes([PROTOCOL_MAJOR, 2, 1, 0])
    wrong_crc = header + ((crc32(header) ^ 1).to_bytes(4, "little"))
    yield f"reject {cobs_encode(wrong_crc).hex()}00 crc"
    yield "reject 050102030400 cobs"  # code byte points past the end
    yield f"reject {cobs_encode(bytes([1, 2, 3])).hex()}00 short"
    packet = bytes([PROTOCOL_MAJOR + 1, 2, 1, 0])
    packet += crc32(packet).to_bytes(4, "little")
    yield f"reject {cobs_encode(packet).hex()}00 major"


def generate_vectors() -> list[str]:
    """All vector lines, deterministic."""
    lines = ["# refbike device_bridge test vectors (python -m device_bridge.vectors)"]
    for data in (b"", b"123456789", b"\x00" * 32, bytes(range(256))):
        lines.append(f"crc32 {_hex(data)} {crc32(data):08x}")
    for raw in (b"", b"\x00", b"\x00\x00", b"\x11\x22\x00\x33", bytes(range(1, 255)), bytes(range(1, 256)), bytes(range(256)) * 2):
        lines.append(f"cobs {_hex(raw)} {cobs_encode(raw).hex()}")
    lines.extend(_frame_vectors())
    table = vector_table()
    image = table.to_image()
    lines.append(f"table {table.n_rows} {crc32(image):08x} {image.hex()}")
    transfer, seq = 0x1234, 100
    push = [Hello(), StatusRequest(), StageBegin(transfer, table.n_rows, len(image), crc32(image))]
    push += [StageChunk(transfer, offset, image[offset : offset + 100]) for offset in range(0, len(image), 100)]
    push += [Verify(transfer), Activate(transfer, crc32(image))]
    for message in push:
        lines.append(f"push {encode_message(message, seq).hex()}")
        seq += 1
    speeds = table.speeds.astype(float)
    probes = [0.0, speeds[0], 1.234, (speeds[3] + speeds[4]) / 2, speeds[5], 4.4, speeds[-1], 9.0]
    rng = np.random.default_rng(11)
    for v in probes:
        F, G = table.gains_at(v)
        lines.append("interp " + " ".join(f"{value:.9g}" for value in (v, *F, *G)))
        x = rng.normal(0, 0.2, 4)
        hand = float(rng.normal(0, 1))
        lines.append("torque " + " ".join(f"{value:.9g}" for value in (v, *x, hand, table.fork_torque(v, x, hand))))
    comp = vector_compensated_table()
    image = comp.to_image()
    lines.append(f"ctable {comp.n_rows} {crc32(image):08x} {image.hex()}")
    for v, x, hand, limit in command_probes():
        command = comp.fork_torque(v, x, hand, limit)
        lines.append("command " + " ".join(repr(float(value)) for value in (v, *x, hand, limit, command)))
    return lines


def write_vectors(path: str | Path) -> Path:
    """Write ``generate_vectors()`` to ``path`` (with a trailing newline)."""
    path = Path(path)
    path.write_text("\n".join(generate_vectors()) + "\n", encoding="ascii")
    return path


if __name__ == "__main__":
    write_vectors(sys.argv[1] if len(sys.argv) > 1 else "vectors.txt")
