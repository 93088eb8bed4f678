"""Run the service under uvicorn, with N worker processes sharing one listening socket.

Two details of uvicorn's own multi-worker mode hurt a CPU-bound service, so the workers are
started here (each one a plain ``uvicorn.Server``):

- its socket is made as ``socket.socket(family)``, whose ``proto`` is 0, and asyncio then skips
  TCP_NODELAY on the accepted connections: Nagle meeting the client's delayed ACK added ~40 ms to
  every keep-alive response. The socket here is made with ``IPPROTO_TCP``.
- asyncio accepts up to ``backlog`` pending connections in one go, so the first worker back from a
  computation grabbed every waiting connection while the other stayed idle. Here asyncio accepts
  one connection per loop pass (``backlog=1``) while the kernel queue stays long (``listen`` is
  called again after start-up), so waiting connections go to whichever worker is free.

    python -m refbike.service.server [--host H] [--port P] [--workers N]
"""

from __future__ import annotations

import argparse
import multiprocessing
import signal
import socket
from typing import Any

import uvicorn

__all__ = ["APP", "bind", "serve", "main"]

APP = "refbike.service.app:create_app_from_env"
LISTEN_BACKLOG = 2048


def bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind((host, port))
    sock.listen(LISTEN_BACKLOG)
    sock.set_inheritable(True)
    return sock


class _FairServer(uvicorn.Server):
    async def startup(self, sockets: list[socket.socket] | None = None) -> None:
        await super().startup(sockets=sockets)
        for sock in sockets or []:
            sock.listen(LISTEN_BACKLOG)  # asyncio set it to config.backlog (1); keep the kernel queue long


def _config(host: str, port: int, log_level: str, access_log: bool) -> uvicorn.Config:
    # X-Forwarded-For / -Proto are believed only from the proxies the settings name: uvicorn's
    # default trusts loopback, so a client there could pick its own address (and dodge the
    # login lockout) by sending the header
    from refbike.service.settings import Settings

    proxies = Settings().trusted_proxies
    return uvicorn.Config(APP, factory=True, host=host, port=port, log_level=log_level, access_log=access_log, backlog=1,
                          proxy_headers=bool(proxies), forwarded_allow_ips=",".join(proxies) if proxies else "")


def _worker(host: str, port: int, log_level: str, access_log: bool, sock: socket.socket) -> None:
    _FairServer(_config(host, port, log_level, access_log)).run(sockets=[sock])


def serve(host: str = "127.0.0.1", port: int = 8000, workers: int = 1, log_level: str = "info", access_log: bool = True) -> None:
    """Serve the app built from the environment's settings (blocks until SIGINT/SIGTERM)."""
    sock = bind(host, port)
    if workers <= 1:
        try:
            _worker(host, port, log_level, access_log, sock)
        finally:
            sock.close()
        return
    ctx = multiprocessing.get_context("spawn")
    procs = [ctx.Process(target=_worker, args=(host, port, log_level, access_log, sock), name=f"refbike-web-{i}")
             for i in range(workers)]
    for p in procs:
        p.start()

    def stop(signum: int, _frame: Any) -> None:
        for p in procs:
            if p.is_alive():
                p.terminate()

    previous = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        for p in procs:
            p.join()
    finally:
        stop(signal.SIGTERM, None)
        for p in procs:
            p.join(10)
        for s, handler in previous.items():
            signal.signal(s, handler)
        sock.close()


def main() -> None:
    parser = argparse.ArgumentParser(description="Run the RefBike web service under uvicorn")
    parser.add_argument("--host", default="127.0.0.1")
    parser.add_argument("--port", type=int, default=8000)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--log-level", default="info")
    parser.add_argument("--no-access-log", action="store_true")
    args = parser.parse_args()
    serve(args.host, args.port, args.workers, args.log_level, not args.no_access_log)


if __name__ == "__main__":
    main()
