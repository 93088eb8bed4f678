"""``refbike serve``: migrate the database, optionally load demo data, run the web service."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from typing import Any

from refbike.cli import CliError

__all__ = ["register", "run", "start_extra_processes"]


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("serve", help="run the web service (embedded SQLite by default)",
                              description="Run the RefBike web service. The database is DATABASE_URL, or a SQLite file in "
                                          "the data folder. Migrations run first (alembic upgrade head).")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    p.add_argument("--workers", type=int, default=1, help="uvicorn worker processes (default 1)")
    p.add_argument("--data-dir", default=None, help="data folder of the embedded database (default ./data or REFBIKE_DATA_DIR)")
    p.add_argument("--demo", action="store_true", help="load demo data and create the demo admin with a one-time password")
    p.add_argument("--no-migrate", action="store_true", help="do not run alembic upgrade head first")
    p.add_argument("--json", action="store_true", help="(accepted for uniformity; serve prints a log)")
    p.set_defaults(func=run)


def _die_with_parent() -> None:
    """In the child: get SIGTERM when the service process dies, however it dies (Linux prctl)."""
    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass  # not Linux: the service's own cleanup still terminates it


def start_extra_processes(settings: Any, args: argparse.Namespace) -> tuple[list[subprocess.Popen], str]:
    """Processes to run beside the service in demo mode: the simulated bike (port 5760 if free).

    Return the started :class:`subprocess.Popen` objects (``run`` terminates them when the service
    stops) and the bike's URL, which the demo device is registered with.
    """
    from refbike.service.demo_bike import PREFERRED_PORT, start_simulated_bike

    bike, url, moved = start_simulated_bike(preexec_fn=_die_with_parent)
    why = f"; port {PREFERRED_PORT} is taken" if moved else ""
    print(f"RefBike demo: simulated bike at {url} (device 'simulated bike'{why})", file=sys.stderr)
    return [bike], url


def run(args: argparse.Namespace) -> dict | None:
    from refbike.service.migrate import upgrade
    from refbike.service.server import serve
    from refbike.service.settings import Settings

    if args.data_dir:
        os.environ["REFBIKE_DATA_DIR"] = os.path.abspath(args.data_dir)
    if args.demo:
        # the demo serves plain http on loopback, where a Secure cookie would never be sent back
        os.environ.setdefault("REFBIKE_COOKIE_SECURE", "false")
    settings = Settings()
    # the worker processes build their settings from the environment: pin the folder they use
    os.environ["REFBIKE_DATA_DIR"] = str(settings.data_dir.resolve())
    url = settings.sqlalchemy_url
    if not args.no_migrate:
        upgrade(url)
    extras: list[subprocess.Popen] = []
    try:
        if args.demo:
            from refbike.service.demo_bike import DemoBikeError

            try:
                extras, bike_url = start_extra_processes(settings, args)
            except DemoBikeError as exc:
                raise CliError(str(exc)) from None
            _load_demo(url, settings, bike_url)
        serve(args.host, args.port, args.workers, settings.log_level)
    finally:
        for proc in extras:
            proc.terminate()
        for proc in extras:
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
    return None


def _load_demo(url: str, settings: Any, bike_url: str) -> None:
    from refbike.service.db import make_engine, make_sessionmaker
    from refbike.service.demo import ensure_demo_admin, load_demo_data

    engine = make_engine(url)
    with make_sessionmaker(engine)() as db:
        ids = load_demo_data(db, simulated_bike_url=bike_url)
        name, password = ensure_demo_admin(db, settings)
    engine.dispose()
    print(f"RefBike demo: bicycles {ids['benchmark_bicycle']} (benchmark) and {ids['thesis_bicycle']} (thesis), "
          f"design {ids['thesis_design']}", file=sys.stderr)
    print(f"RefBike demo admin: user {name!r}, password {password!r} (shown once; a new one each demo start)",
          file=sys.stderr, flush=True)
