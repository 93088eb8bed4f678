"""Benchmark: push and verify a 200-row gain table at 115200 baud through the simulated bike.

The simulated bike runs as its own process (as the run command starts it) and paces every byte
at 115200 baud 8N1 in both directions. The figure of merit is

    ratio = push time / (table image bytes x 10 bits / 115200 bit/s)

i.e. against the time the table's own bytes need on the wire; framing, replies, HELLO, STATUS,
VERIFY and ACTIVATE all count as overhead. The issue asks for ratio <= 1.5; exit status 1 if not.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time

import numpy as np

from device_bridge.push import PushOutcome, push_table
from device_bridge.table import DeviceImage
from device_bridge.transport import SerialTransport, wire_time

BAUD = 115200
N_ROWS = 200
REPEATS = 5
LIMIT = 1.5


def _table(seed: int) -> DeviceImage:
    rng = np.random.default_rng(seed)
    speeds = np.linspace(0.5, 8.0, N_ROWS)
    return DeviceImage(speeds, rng.normal(0, 20, (N_ROWS, 4)), rng.normal(0, 1, (N_ROWS, 2)))


def main() -> int:
    process = subprocess.Popen(
        [sys.executable, "-m", "device_bridge.simbike", "--listen", "socket://127.0.0.1:0", "--baud", str(BAUD)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        line = process.stdout.readline()
        if not line.startswith("simbike listening on "):
            print(f"simbike failed to start: {line!r}", file=sys.stderr)
            return 2
        url = line.split(" on ", 1)[1].strip()
        ratios, durations = [], []
        with SerialTransport(url, baudrate=BAUD) as transport:
            for repeat in range(REPEATS):
                table = _table(repeat)
                sent0, received0 = transport.stats.bytes_sent, transport.stats.bytes_received
                t0 = time.monotonic()
                result = push_table(transport, table, who="bench")
                elapsed = time.monotonic() - t0
                if result.outcome is not PushOutcome.ACTIVATED:
                    print(f"push {repeat} {result.outcome.value}: {result.reason}", file=sys.stderr)
                    return 2
                image_time = wire_time(len(table.to_image()), BAUD)
                sent = transport.stats.bytes_sent - sent0
                received = transport.stats.bytes_received - received0
                ratios.append(elapsed / image_time)
                durations.append(elapsed)
                print(f"push {repeat}: {elapsed * 1000:.0f} ms, image {len(table.to_image())} B "
                      f"({image_time * 1000:.0f} ms on the wire), protocol sent {sent} B / received {received} B "
                      f"({wire_time(sent, BAUD) * 1000:.0f} ms host->bike), ratio {elapsed / image_time:.3f}")
    finally:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
    ratio = statistics.median(ratios)
    print(f"bench_push: {N_ROWS}-row table at {BAUD} baud: median {statistics.median(durations) * 1000:.0f} ms, "
          f"ratio to image wire time {ratio:.3f} (limit {LIMIT})")
    return 0 if ratio <= LIMIT else 1


if __name__ == "__main__":
    sys.exit(main())
