"""The simulated bike as a context manager, for tests and scripts that need one running.

    with running_simbike("--csv") as url:   # e.g. "socket://127.0.0.1:40123"
        ...

The bike listens on a free port chosen by the OS (``--listen socket://127.0.0.1:0``) and reports
the URL on its first output line, so there is no race between picking a port and binding it.
It is terminated (killed after 10 s) when the block ends, however it ends.
"""

from __future__ import annotations

import select
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["running_simbike"]

_READY = "simbike listening on "


@contextmanager
def running_simbike(*extra: str, paced: bool = False, timeout_s: float = 30.0) -> Iterator[str]:
    """Start ``python -m device_bridge.simbike`` on a free port and yield its pyserial URL.

    Parameters
    ----------
    *extra : str
        More command-line options of the simulated bike (``--csv``, ``--plant P``, ...).
    paced : bool
        Pace bytes at the baud rate (default: unpaced, ``--baud 0``, for fast tests).
    timeout_s : float
        How long to wait for the bike to listen, s.
    """
    cmd = [sys.executable, "-m", "device_bridge.simbike", "--listen", "socket://127.0.0.1:0", *extra]
    if not paced:
        cmd += ["--baud", "0"]
    bike = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        deadline = time.monotonic() + timeout_s
        line = ""
        while time.monotonic() < deadline and not line.startswith(_READY):
            if bike.poll() is not None:
                raise RuntimeError(f"simulated bike exited with {bike.returncode} before listening")
            ready, _, _ = select.select([bike.stdout], [], [], 0.2)
            if ready:
                line = bike.stdout.readline()
        if not line.startswith(_READY):
            raise RuntimeError(f"simulated bike not listening after {timeout_s:g} s")
        yield line[len(_READY):].strip()
    finally:
        bike.terminate()
        try:
            bike.wait(10)
        except subprocess.TimeoutExpired:
            bike.kill()
            bike.wait()
