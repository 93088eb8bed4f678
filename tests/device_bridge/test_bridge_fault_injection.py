"""1000 pushes against the simulated bike with random faults on the link and in the device.

Invariants: no corrupted or partial table is ever activated, and every push ends activated (the
device runs exactly the pushed table) or reported failed (the previous table still runs), or,
only when the link died right after ACTIVATE, unconfirmed with one of the two whole tables active.
"""

from __future__ import annotations

import time
from collections import Counter

import numpy as np

from bridge_helpers import random_table
from device_bridge.push import PushOutcome, push_table
from device_bridge.simbike import BikeServer, FaultPlan, SimulatedBicycle, SimulatedFirmware
from device_bridge.transport import SerialTransport

N_PUSHES = 1000
FAULTS = FaultPlan(
    drop_byte=0.0005, flip_byte=0.0005, disconnect=0.02, reboot=0.006, slow_reply=0.01,
    slow_reply_s=0.02, reboot_downtime_s=0.005, seed=7,
)  # fmt: skip


def _active_image(firmware: SimulatedFirmware) -> bytes | None:
    active = firmware.store.active
    return None if active is None else active.image


def test_thousand_pushes_with_random_faults_never_activate_a_partial_table() -> None:
    rng = np.random.default_rng(99)
    firmware = SimulatedFirmware(SimulatedBicycle(), seed=3)
    server = BikeServer(firmware, baudrate=None, faults=FAULTS).start()
    transport = SerialTransport(server.url, baudrate=None, reply_timeout=0.012, retries=4, reconnect_attempts=4, reconnect_delay=0.002)
    outcomes: Counter[str] = Counter()
    pushed_images: set[bytes] = set()
    t0 = time.monotonic()
    try:
        for index in range(N_PUSHES):
            table = random_table(rng, int(rng.integers(1, 16)))
            image = table.to_image()
            pushed_images.add(image)
            before = _active_image(firmware)
            result = push_table(transport, table, who=f"fault-test-{index}", chunk_size=64)
            after = _active_image(firmware)
            outcomes[result.outcome.value] += 1
            assert result.table_hash == table.content_hash
            if result.outcome is PushOutcome.ACTIVATED:
                assert result.verified and after == image, result
            elif result.outcome is PushOutcome.FAILED:
                assert result.reason, result
                assert after == before, f"push {index} reported failed but the active table changed: {result}"
            else:
                assert after in (before, image), result
    finally:
        transport.close()
        server.stop()
    elapsed = time.monotonic() - t0
    print(f"\n{N_PUSHES} pushes in {elapsed:.1f} s: {dict(outcomes)}; injected {server.counts}")
    # Every table ever swapped in was one of ours, whole (images are compared byte for byte).
    assert firmware.activations and set(firmware.activations) <= pushed_images
    assert sum(outcomes.values()) == N_PUSHES
    # The faults really happened, and the protocol still got most tables through.
    counts = server.counts
    assert counts.dropped_bytes and counts.flipped_bytes and counts.disconnects and counts.reboots and counts.slow_replies
    assert outcomes["activated"] > 0.5 * N_PUSHES
    assert outcomes["failed"] > 0
