"""The simulated bike ``refbike serve --demo`` starts beside the service.

It listens on 127.0.0.1:5760 when that port is free and on a free port otherwise; the demo's
device is registered with the URL actually used, so it never points at whatever else holds 5760.
"""

from __future__ import annotations

import errno
import selectors
import socket
import subprocess
import sys
import threading
import time

__all__ = ["PREFERRED_PORT", "DemoBikeError", "start_simulated_bike"]

PREFERRED_PORT = 5760
_READY = "simbike listening on "


class DemoBikeError(RuntimeError):
    """The simulated bike did not start; the message is one line saying why."""


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                return False
            raise
    return True


def _drain(stream) -> None:
    for _ in stream:  # keep the pipe from filling; the bike says nothing after its first line
        pass


class _PortTaken(DemoBikeError):
    """The requested port was bound by someone else before the bike could take it."""


def _launch(port: int, timeout_s: float, preexec_fn) -> tuple[subprocess.Popen, str]:
    """Start the bike on ``port`` (0: any free one) and return it with its "listening" line."""
    proc = subprocess.Popen([sys.executable, "-m", "device_bridge.simbike", "--listen", f"socket://127.0.0.1:{port}"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=preexec_fn)
    assert proc.stdout is not None and proc.stderr is not None
    deadline = time.monotonic() + timeout_s
    line = ""
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        while not line.startswith(_READY):
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not sel.select(remaining):
                proc.kill()
                raise DemoBikeError(f"the demo's simulated bike did not start within {timeout_s:g} s")
            line = proc.stdout.readline()
            if not line:  # it exited
                err = proc.stderr.read().strip().splitlines()
                proc.wait()
                last = err[-1] if err else "no message"
                if port and f"[Errno {errno.EADDRINUSE}]" in last:
                    raise _PortTaken(last)
                raise DemoBikeError(f"the demo's simulated bike exited ({proc.returncode}): {last}")
    return proc, line


def start_simulated_bike(preferred_port: int = PREFERRED_PORT, timeout_s: float = 60.0,
                         preexec_fn=None) -> tuple[subprocess.Popen, str, bool]:
    """Start ``python -m device_bridge.simbike`` on 127.0.0.1 and wait until it listens.

    Parameters
    ----------
    preferred_port : int
        Used when free; otherwise the bike takes any free port.
    timeout_s : float
        How long to wait for the bike's "listening" line, s.
    preexec_fn : callable, optional
        Run in the child before it starts (``serve`` ties the bike's life to its own).

    Returns
    -------
    process : subprocess.Popen
    url : str
        The pyserial URL the bike listens on, e.g. ``socket://127.0.0.1:5760``.
    moved : bool
        True when ``preferred_port`` was taken and another port is used.

    Raises
    ------
    DemoBikeError
        When the bike exits or stays silent.
    """
    moved = not _port_free(preferred_port)
    try:
        proc, line = _launch(0 if moved else preferred_port, timeout_s, preexec_fn)
    except _PortTaken:  # another process bound it between the check and the bike's own bind
        moved = True
        proc, line = _launch(0, timeout_s, preexec_fn)
    for stream in (proc.stdout, proc.stderr):
        threading.Thread(target=_drain, args=(stream,), daemon=True, name="simbike-output").start()
    return proc, line[len(_READY):].strip(), moved
