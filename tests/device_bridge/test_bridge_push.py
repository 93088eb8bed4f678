"""Transport and push against the simulated bike (in-process, loopback socket)."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from bridge_helpers import random_table
from device_bridge.errors import DeviceNack, LinkLost, LinkTimeout, PushError, SchemaMismatch
from device_bridge.framing import crc32
from device_bridge.messages import NackCode, Rollback, StatusReply, StatusRequest
from device_bridge.push import PushOutcome, PushProgress, connect, push_table, read_status, rollback
from device_bridge.simbike import BikeServer, SimulatedFirmware
from device_bridge.simbike.table_store import TableStore
from device_bridge.table import DeviceImage
from device_bridge.transport import SerialTransport
from device_bridge.url_policy import UrlPolicy


def _transport(server: BikeServer, **options) -> SerialTransport:
    options.setdefault("baudrate", None)
    options.setdefault("reply_timeout", 0.1)
    return SerialTransport(server.url, **options)


@pytest.mark.parametrize(("chunk_size", "window"), [(240, 3), (17, 1), (64, 8)])
def test_push_activates_and_reports_progress(bike_server: BikeServer, rng, chunk_size: int, window: int) -> None:
    table = random_table(rng, 40)
    progress: list[PushProgress] = []
    with _transport(bike_server) as transport:
        result = push_table(transport, table, who="alice", progress=progress.append, chunk_size=chunk_size, window=window)
        status = read_status(transport)
    assert result.outcome is PushOutcome.ACTIVATED and result.ok and result.verified, result
    assert result.who == "alice" and result.table_hash == table.content_hash and result.n_rows == 40
    assert result.retries == 0 and result.reconnects == 0  # a clean link needs neither
    assert status.active_crc == crc32(table.to_image()) == result.active_crc_after
    assert bike_server.firmware.store.active.table == table
    fractions = [p.fraction for p in progress]
    assert fractions == sorted(fractions) and fractions[-1] == 1.0 and progress[-1].stage == "done"
    assert [p.stage for p in progress if p.stage == "stage"] and progress[-2].bytes_done == 40 * 28
    assert result.to_dict()["outcome"] == "activated"


def test_rollback_swaps_back_to_the_previous_table(bike_server: BikeServer, rng) -> None:
    first, second = random_table(rng, 5), random_table(rng, 7)
    with _transport(bike_server) as transport:
        with pytest.raises(DeviceNack) as refused:
            rollback(transport)
        assert refused.value.code == NackCode.NO_PREVIOUS
        assert push_table(transport, first, who="t").ok and push_table(transport, second, who="t").ok
        assert rollback(transport) == crc32(first.to_image())
        status = read_status(transport)
    assert (status.active_rows, status.previous_rows) == (5, 7)
    assert bike_server.firmware.store.active.table == first


class _BitRotStore(TableStore):
    """Staging RAM that flips a bit in what it stores: only the read-back CRC can notice."""

    def write(self, transfer_id: int, offset: int, data: bytes) -> int:
        data = bytearray(data)
        data[0] ^= 0x08
        return super().write(transfer_id, offset, bytes(data))


def test_corruption_inside_the_device_fails_verify_and_keeps_the_previous_table(bike_server: BikeServer, rng) -> None:
    good, next_table = random_table(rng, 6), random_table(rng, 6)
    with _transport(bike_server) as transport:
        assert push_table(transport, good, who="t").ok
        firmware = bike_server.firmware
        firmware.store = _BitRotStore(active=firmware.store.active, previous=firmware.store.previous)
        result = push_table(transport, next_table, who="t")
        with pytest.raises(PushError) as raised:
            push_table(transport, next_table, who="t", raise_on_failure=True)
    assert result.outcome is PushOutcome.FAILED and not result.verified
    assert "read-back CRC" in result.reason
    assert result.active_crc_after == result.active_crc_before == crc32(good.to_image())
    assert raised.value.result.outcome is PushOutcome.FAILED
    assert firmware.store.active.table == good


def test_schema_mismatch_is_refused_before_anything_is_staged(bike_server: BikeServer, rng) -> None:
    with _transport(bike_server) as transport:
        with pytest.raises(SchemaMismatch) as refused:
            connect(transport, 3)  # a table layout no firmware knows
        assert isinstance(refused.value.__cause__, DeviceNack) and refused.value.__cause__.code == NackCode.SCHEMA_MISMATCH
    assert bike_server.firmware.store.active is None and bike_server.firmware.store.transfer_id == 0


def _compensated(rng) -> DeviceImage:
    plain = random_table(rng, 5)
    return DeviceImage.with_compensation(plain.speeds, plain.F, plain.G, fork_encoder_scale=0.82, motor_torque_gain=0.9,
                                       coulomb_tau=0.2, coulomb_width=0.5)


def test_compensated_table_is_pushed_whole(bike_server: BikeServer, rng) -> None:
    table = _compensated(rng)
    with _transport(bike_server) as transport:
        result = push_table(transport, table, who="t")
    assert result.ok, result.reason
    active = bike_server.firmware.store.active.table
    assert active == table and active.schema_id == 2
    np.testing.assert_array_equal(active.compensation, table.compensation)


def test_old_firmware_refuses_a_compensated_table_rather_than_ignoring_it(rng) -> None:
    from device_bridge.messages import StageAck, StageBegin

    firmware = SimulatedFirmware(None, seed=1, schemas=(1,))  # a firmware from before the compensation block
    with BikeServer(firmware, "socket://127.0.0.1:0") as server, _transport(server) as transport:
        result = push_table(transport, _compensated(rng), who="t")
        assert result.outcome is PushOutcome.FAILED and result.error_type == "SchemaMismatch"
        assert "compensation" in result.reason
        assert firmware.store.active is None
        image = _compensated(rng).to_image()  # even past HELLO its store will not take the image
        with pytest.raises(DeviceNack) as refused:
            transport.request(StageBegin(7, 5, len(image), crc32(image)), StageAck)
        assert refused.value.code == NackCode.TOO_LARGE
        assert push_table(transport, random_table(rng, 5), who="t").ok  # plain tables still run


def test_request_to_a_silent_peer_times_out_after_the_retries() -> None:
    # loop:// echoes our own requests back: no reply ever arrives.
    transport = SerialTransport("loop://", baudrate=None, reply_timeout=0.01, retries=2, policy=UrlPolicy(allow_loop=True))
    with transport, pytest.raises(LinkTimeout):
        transport.request(StatusRequest(), StatusReply)
    assert transport.stats.retries == 2 and transport.stats.timeouts == 3


def test_unreachable_port_raises_link_lost() -> None:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]  # closed again when the block ends: nobody listens
    transport = SerialTransport(f"socket://127.0.0.1:{port}", baudrate=None, reconnect_attempts=1, reconnect_delay=0.001)
    with pytest.raises(LinkLost):
        transport.request(Rollback(), StatusReply)


def test_a_reboot_mid_push_fails_it_and_the_table_from_flash_survives(bike_server: BikeServer, rng) -> None:
    first, second = random_table(rng, 4), random_table(rng, 60)
    with _transport(bike_server) as transport:
        assert push_table(transport, first, who="t").ok
        firmware = bike_server.firmware

        def reboot_midway(progress: PushProgress) -> None:
            if progress.stage == "stage" and progress.bytes_done >= 240 and firmware.store.state != 0:
                firmware.boot()

        result = push_table(transport, second, who="t", progress=reboot_midway, chunk_size=120, window=1)
    assert result.outcome is PushOutcome.FAILED and "NO_TRANSFER" in result.reason
    assert firmware.store.active.table == first and firmware.boot_count == 2


def test_pushes_over_a_pty(rng) -> None:
    firmware = SimulatedFirmware(None, seed=5)
    with BikeServer(firmware, "pty", baudrate=None) as server:
        assert server.url.startswith("/dev/")
        with SerialTransport(server.url, baudrate=None, reply_timeout=0.2) as transport:
            results = [push_table(transport, random_table(rng, n), who="pty") for n in (1, 9, 120)]
    assert [r.outcome for r in results] == [PushOutcome.ACTIVATED] * 3
    assert firmware.store.active.table.n_rows == 120
    assert np.isfinite(results[-1].duration_s)


def test_paced_link_really_takes_the_wire_time(rng) -> None:
    """The benchmark's throttle is honest: a push cannot beat the bytes' time at 115200 baud."""
    from device_bridge.transport import wire_time

    table = random_table(rng, 60)
    firmware = SimulatedFirmware(None, seed=6)
    with BikeServer(firmware, baudrate=115200, loop_hz=0) as server, SerialTransport(server.url, baudrate=115200) as transport:
        result = push_table(transport, table, who="pace")
        sent = transport.stats.bytes_sent
    assert result.ok
    assert result.duration_s >= wire_time(sent, 115200)
    assert result.duration_s <= 3 * wire_time(len(table.to_image()), 115200)


class _DiesAfterActivate(SimulatedFirmware):
    """Executes ACTIVATE, then its link goes silent for good (cable cut at the worst moment)."""

    mute = False

    def receive(self, data: bytes) -> list[bytes]:
        replies = super().receive(data)
        if self.mute:
            return []
        if self.store.last_activated_transfer:
            self.mute = True
            return []
        return replies


def test_link_lost_right_after_activate_is_reported_unconfirmed(rng) -> None:
    table = random_table(rng, 8)
    firmware = _DiesAfterActivate(None, seed=8)
    with BikeServer(firmware, baudrate=None, loop_hz=0) as server:
        with SerialTransport(server.url, baudrate=None, reply_timeout=0.02, retries=2) as transport:
            result = push_table(transport, table, who="t")
    assert result.outcome is PushOutcome.UNCONFIRMED and not result.ok
    assert result.verified and result.active_crc_after is None and "LinkTimeout" in result.reason
    assert firmware.store.active.table == table  # what the bike really runs: the new table, whole


def test_faults_injected_on_request_over_the_protocol(rng) -> None:
    from device_bridge.messages import Ack, SimFault, SimInjectFault

    firmware = SimulatedFirmware(None, seed=9)
    with BikeServer(firmware, baudrate=None, loop_hz=0) as server:
        with SerialTransport(server.url, baudrate=None, reply_timeout=0.05) as transport:
            boot_id = read_status(transport).boot_id
            transport.request(SimInjectFault(SimFault.REBOOT_NOW), Ack)
            time.sleep(0.05)
            assert read_status(transport).boot_id != boot_id and server.counts.reboots == 1
            transport.request(SimInjectFault(SimFault.DISCONNECT_NOW), Ack)
            time.sleep(0.05)
            assert push_table(transport, random_table(rng, 3), who="t").ok  # reconnects by itself
            assert server.counts.disconnects == 1 and transport.stats.reconnects >= 1
            transport.request(SimInjectFault(SimFault.FLIP_BYTE, 0.01), Ack)
            assert server.faults.flip_byte == pytest.approx(0.01)
            with pytest.raises(DeviceNack):
                transport.request(SimInjectFault(SimFault.DROP_BYTE, 2.0), Ack)
