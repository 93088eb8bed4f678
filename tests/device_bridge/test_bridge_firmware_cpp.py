"""The firmware reference library, compiled with g++ on the host, against the Python vectors."""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import pytest

import device_bridge
from device_bridge.vectors import generate_vectors, write_vectors

FIRMWARE = Path(device_bridge.__file__).parent / "firmware"
GXX = shutil.which("g++")
needs_gxx = pytest.mark.skipif(GXX is None, reason="g++ is not installed: cannot build device_bridge/firmware on this host")


def _same_vector_line(committed: str, generated: str) -> bool:
    """Frames, hashes and tables must match byte for byte; a ``command`` line holds floating-point
    results of the Python law, whose last digit depends on the machine's BLAS kernels (seen: one ulp
    between two Xeons), so its numbers are compared to 1e-12 relative (the firmware test uses 1e-9)."""
    if not committed.startswith("command ") or not generated.startswith("command "):
        return committed == generated
    a, b = committed.split()[1:], generated.split()[1:]
    return len(a) == len(b) and all(math.isclose(float(x), float(y), rel_tol=1e-12, abs_tol=1e-15) for x, y in zip(a, b, strict=True))


def test_committed_vectors_match_the_codec() -> None:
    """Firmware developers without Python use the committed file: it must not drift."""
    committed = (FIRMWARE / "test" / "vectors.txt").read_text(encoding="ascii").splitlines()
    generated = generate_vectors()
    assert len(committed) == len(generated), "regenerate with: python -m device_bridge.vectors device_bridge/firmware/test/vectors.txt"
    drifted = [i + 1 for i, (a, b) in enumerate(zip(committed, generated, strict=True)) if not _same_vector_line(a, b)]
    assert not drifted, f"vectors.txt lines {drifted[:5]} drifted: regenerate with: python -m device_bridge.vectors device_bridge/firmware/test/vectors.txt"


def test_a_changed_command_digit_is_seen_as_drift() -> None:
    line = "command 1.0 0.1 0.2 0.3 0.4 0.5 1000000000.0 -0.5300930877575533"
    assert _same_vector_line(line, line.replace("-0.5300930877575533", "-0.530093087757553"))
    assert not _same_vector_line(line, line.replace("-0.5300930877575533", "-0.5300930877"))
    assert not _same_vector_line("frame 01 02", "frame 01 03")


@pytest.fixture(scope="module")
def firmware_test_binary(tmp_path_factory: pytest.TempPathFactory) -> Path:
    build = tmp_path_factory.mktemp("firmware-build")
    objects = []
    for source in sorted((FIRMWARE / "src" / "refbike_fw").glob("*.cpp")):
        obj = build / (source.stem + ".o")
        # The library builds under the Teensy's constraints: no exceptions, no RTTI, no warnings.
        subprocess.run(
            [GXX, "-std=c++17", "-O2", "-Wall", "-Wextra", "-Werror", "-fno-exceptions", "-fno-rtti",
             f"-I{FIRMWARE / 'src'}", "-c", str(source), "-o", str(obj)],
            check=True, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        objects.append(str(obj))
    binary = build / "test_firmware"
    subprocess.run(
        [GXX, "-std=c++17", "-O1", f"-I{FIRMWARE / 'src'}", str(FIRMWARE / "test" / "test_firmware.cpp"), *objects, "-o", str(binary)],
        check=True, capture_output=True, text=True, timeout=120,
    )
    return binary


@needs_gxx
def test_firmware_library_passes_on_the_python_vectors(firmware_test_binary: Path, tmp_path: Path) -> None:
    vectors = write_vectors(tmp_path / "vectors.txt")
    run = subprocess.run([str(firmware_test_binary), str(vectors)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "0 failures" in run.stdout
    for kind in ("crc32", "cobs", "frame", "reject", "push", "interp", "torque", "ctable", "command"):
        assert f"{kind} vectors: 0" not in run.stdout


@needs_gxx
def test_firmware_tests_fail_on_a_wrong_vector(firmware_test_binary: Path, tmp_path: Path) -> None:
    lines = generate_vectors()
    index = next(k for k, line in enumerate(lines) if line.startswith("interp "))
    fields = lines[index].split()
    fields[2] = repr(float(fields[2]) + 0.5)  # F1 off by 0.5 N m/rad
    lines[index] = " ".join(fields)
    cmd = next(k for k, line in enumerate(lines) if line.startswith("command "))
    fields = lines[cmd].split()
    fields[-1] = repr(float(fields[-1]) + 1e-8)  # the compensated command off by 1e-8 N m: beyond 1e-9
    lines[cmd] = " ".join(fields)
    crc_index = next(k for k, line in enumerate(lines) if line.startswith("crc32 31323334"))
    lines[crc_index] = lines[crc_index][:-1] + ("0" if lines[crc_index][-1] != "0" else "1")
    bad = tmp_path / "bad.txt"
    bad.write_text("\n".join(lines) + "\n", encoding="ascii")
    run = subprocess.run([str(firmware_test_binary), str(bad)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 1
    assert "3 failures" in run.stdout


def test_bridge_law_is_the_contract_law() -> None:
    """The bridge's float64 law on the float32 table (what the C++ reference matches to 1e-9) is
    the dynamics core's firmware_command on the same numbers."""
    from device_bridge.table import COMPENSATION_FIELDS
    from device_bridge.vectors import command_probes, vector_compensated_table
    from refbike.dynamics.compensation import Compensation, firmware_command

    table = vector_compensated_table()
    block = dict(zip(COMPENSATION_FIELDS, map(float, table.compensation)))
    comp = Compensation(**block)
    for v, x, hand, limit in command_probes():
        expected = firmware_command(table.speeds.astype(float), table.F.astype(float), table.G.astype(float), comp, x, v, hand, limit)
        assert table.fork_torque(v, x, hand, limit) == pytest.approx(expected, abs=1e-12)
