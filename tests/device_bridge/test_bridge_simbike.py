"""The simulated bike: physics against the domain brief, perturbations, and its command line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from device_bridge.messages import Ack, ControllerMode, Perturb, PerturbationKind, SimSetSpeed
from device_bridge.push import push_table, read_status, set_controller
from device_bridge.simbike import BikeServer, SilGains, SimulatedBicycle, SimulatedFirmware, default_plant_path
from device_bridge.table import DeviceImage
from device_bridge.transport import SerialTransport

SHARED_PLANT = Path(__file__).resolve().parents[3] / "shared" / "data" / "sbw-thesis-2024" / "plant.json"
# Plant + SIL weave eigenvalues of the domain brief (continuous time), rad/s.
BRIEF_WEAVE = {1.5: -3.389 + 5.527j, 2.0: -2.770 + 7.216j, 3.0: -2.445 + 8.997j, 4.0: -2.194 + 9.614j, 5.0: -1.911 + 9.412j}


def _sil_table(speeds: np.ndarray, sil: SilGains = SilGains()) -> DeviceImage:
    """A gain table that reproduces the SIL controller below v_avg (feedback on phidot only)."""
    F = np.zeros((len(speeds), 4))
    F[:, 2] = sil.k_low * (sil.v_avg - speeds)
    return DeviceImage(speeds, F, np.column_stack([np.zeros(len(speeds)), np.ones(len(speeds))]))


def _closed_loop_weave(bicycle: SimulatedBicycle, speed: float) -> complex:
    bicycle.set_speed(speed)
    _, _, Ad, Bd = bicycle._matrices()
    K = np.array([0.0, 0.0, bicycle.sil.k_low * (bicycle.sil.v_avg - speed), 0.0])
    eigenvalues = np.log(np.linalg.eigvals(Ad + np.outer(Bd[:, 1], K)).astype(complex)) / bicycle.sample_time
    return max(eigenvalues, key=lambda z: z.imag)


def test_shipped_plant_is_the_thesis_plant() -> None:
    if not SHARED_PLANT.exists():
        pytest.skip(f"{SHARED_PLANT} not beside the checkout")
    assert json.loads(default_plant_path().read_text()) == json.loads(SHARED_PLANT.read_text())


@pytest.mark.parametrize("speed", sorted(BRIEF_WEAVE))
def test_sampled_plant_with_sil_converges_to_the_brief_weave(speed: float) -> None:
    fine = SimulatedBicycle(sample_time=0.0005)
    assert abs(_closed_loop_weave(fine, speed) - BRIEF_WEAVE[speed]) < 0.05
    at_100_hz = SimulatedBicycle()  # the 100 Hz loop shifts it a little (zero-order hold)
    assert abs(_closed_loop_weave(at_100_hz, speed) - BRIEF_WEAVE[speed]) < 0.4


def test_table_mode_with_sil_gains_reproduces_sil_mode_and_uses_the_table() -> None:
    table = _sil_table(np.array([1.0, 3.0, 6.0]))
    runs = {}
    for mode in (ControllerMode.SIL, ControllerMode.TABLE):
        bicycle = SimulatedBicycle(speed=3.0)
        bicycle.impulse(4.0, 0.1)
        runs[mode] = np.array([bicycle.step(mode, table) for _ in range(300)])
    np.testing.assert_allclose(runs[ControllerMode.TABLE], runs[ControllerMode.SIL], atol=1e-6)
    lean_rate = runs[ControllerMode.SIL][:, 3]
    assert np.abs(lean_rate[:60]).max() > 0.02 and np.abs(lean_rate[-50:]).max() < 0.05 * np.abs(lean_rate).max()
    # a table with no feedback makes the same bike diverge (it is unstable below the weave speed)
    bicycle = SimulatedBicycle(speed=3.0)
    bicycle.impulse(4.0, 0.1)
    free = DeviceImage([1.0, 6.0], np.zeros((2, 4)), np.zeros((2, 2)))
    rows = np.array([bicycle.step(ControllerMode.TABLE, free) for _ in range(300)])
    assert np.abs(rows[-50:, 3]).max() > np.abs(rows[:60, 3]).max()


def test_perturbations_appear_in_the_telemetry(tmp_path: Path) -> None:
    from device_bridge.telemetry import FramedTelemetryRecorder

    firmware = SimulatedFirmware(SimulatedBicycle(speed=4.0), seed=2)
    with BikeServer(firmware, baudrate=None) as server, SerialTransport(server.url, baudrate=None, reply_timeout=0.2) as transport:
        assert push_table(transport, _sil_table(np.linspace(1.0, 6.0, 6)), who="t").ok
        set_controller(transport, ControllerMode.TABLE)
        transport.request(SimSetSpeed(3.0), Ack)
        recorder = FramedTelemetryRecorder(transport)
        recorder.start(tmp_path / "trial.log")
        transport.request(Perturb(PerturbationKind.IMPULSE, 5.0, 0.0, 0.1), Ack)
        time.sleep(0.6)
        transport.request(Perturb(PerturbationKind.SINE, 1.0, 2.0, 10.0), Ack)
        time.sleep(0.8)
        path = recorder.stop()
        assert read_status(transport).controller_mode == ControllerMode.TABLE
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert data.shape[1] == 13 and 80 <= data.shape[0] <= 200 and recorder.gaps == 0
    np.testing.assert_allclose(data[:, 1], 3.0)  # speed column
    pulse = data[:, 7]  # lean_torque
    assert 8 <= np.count_nonzero(pulse == 5.0) <= 11
    hand = data[:, 8]
    assert np.abs(hand).max() == pytest.approx(1.0, abs=0.02)
    crossings = np.count_nonzero(np.diff(np.sign(hand[hand != 0])) != 0)
    assert 2 <= crossings <= 5  # 2 Hz for ~0.8 s


def _start_cli(*args: str) -> tuple[subprocess.Popen[str], str]:
    process = subprocess.Popen(
        [sys.executable, "-m", "device_bridge.simbike", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    deadline = time.monotonic() + 30
    line = ""
    while time.monotonic() < deadline and process.poll() is None:
        line = process.stdout.readline()
        if line.startswith("simbike listening on "):
            return process, line.split(" on ", 1)[1].strip()
    process.kill()
    raise AssertionError(f"simbike did not start: {line!r} {process.stderr.read()}")


def _stop(process: subprocess.Popen[str]) -> None:
    process.terminate()
    try:
        assert process.wait(timeout=10) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(timeout=5)


@pytest.mark.parametrize("where", [("--listen", "socket://127.0.0.1:0"), ("--pty",)])
def test_command_line_bike_takes_a_push_and_streams(where: tuple[str, ...], tmp_path: Path) -> None:
    from device_bridge.telemetry import FramedTelemetryRecorder

    plant = SHARED_PLANT if SHARED_PLANT.exists() else default_plant_path()
    process, url = _start_cli(*where, "--baud", "0", "--plant", str(plant), "--speed", "3")
    try:
        with SerialTransport(url, baudrate=None, reply_timeout=0.3) as transport:
            assert push_table(transport, _sil_table(np.linspace(1.0, 6.0, 30)), who="cli").ok
            recorder = FramedTelemetryRecorder(transport)
            recorder.start(tmp_path / "cli.log")
            time.sleep(0.3)
            recorder.stop()
        assert recorder.rows >= 15
    finally:
        _stop(process)


def test_command_line_csv_mode_is_recorded_in_the_teensy_format(tmp_path: Path) -> None:
    from device_bridge.telemetry import CsvStreamRecorder
    from refbike.trials.teensy_writer import TEENSY_HEADER

    process, url = _start_cli("--listen", "socket://127.0.0.1:0", "--csv", "--impulse-every", "0.2")
    try:
        recorder = CsvStreamRecorder(url)
        recorder.start(tmp_path / "legacy.log")
        time.sleep(0.6)
        path = recorder.stop()
    finally:
        _stop(process)
    lines = path.read_text().splitlines()
    assert lines[0] == TEENSY_HEADER and recorder.error is None
    assert len(lines) - 1 == recorder.rows >= 30
    assert all(len(line.split(",")) == 13 and all(len(f.split(".")[1]) == 5 for f in line.split(",")) for line in lines[1:])
    assert np.abs(np.loadtxt(path, delimiter=",", skiprows=1)[:, 7]).max() == pytest.approx(5.0)


def test_bad_fault_spec_is_reported() -> None:
    run = subprocess.run([sys.executable, "-m", "device_bridge.simbike", "--pty", "--faults", "gremlins=1"], capture_output=True, text=True, timeout=30)
    assert run.returncode == 2 and "gremlins" in run.stderr


def test_recorded_impulse_trial_shows_the_sampled_weave(tmp_path: Path) -> None:
    """Analyse a recorded simulated trial as the thesis did a real one: the lean rate after a push
    oscillates at the weave frequency of the (sampled) plant + SIL loop."""
    from device_bridge.telemetry import FramedTelemetryRecorder
    from refbike.trials.filenames import trial_file_name

    speed = 4.0
    expected = _closed_loop_weave(SimulatedBicycle(), speed)
    firmware = SimulatedFirmware(SimulatedBicycle(speed=speed), seed=4)
    with BikeServer(firmware, baudrate=115200) as server, SerialTransport(server.url) as transport:
        recorder = FramedTelemetryRecorder(transport)
        recorder.start(tmp_path / trial_file_name("impulse", "sil", speed))
        transport.request(Perturb(PerturbationKind.IMPULSE, 8.0, 0.0, 0.05), Ack)
        time.sleep(1.2)
        path = recorder.stop()
    assert path.name == "eigen_normal_sil6.5n2_14.4kph.log"
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    start = int(np.flatnonzero(data[:, 7])[-1]) + 1  # first row after the push
    lean_rate = data[start : start + 100, 3]
    crossings = np.flatnonzero(np.diff(np.sign(lean_rate)) != 0)
    assert len(crossings) >= 3
    half_period = np.mean(np.diff(crossings)) * 0.01
    assert np.pi / half_period == pytest.approx(expected.imag, rel=0.06)
    peaks = np.abs(lean_rate[: crossings[2]])
    assert peaks[: crossings[0] + 1].max() > np.abs(lean_rate[crossings[1] : crossings[2] + 1]).max()  # it decays
