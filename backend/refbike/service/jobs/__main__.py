"""``python -m refbike.service.jobs``: a job worker against the configured database, until interrupted."""

from __future__ import annotations

import logging
import signal
import threading

from refbike.service.db import make_engine, make_sessionmaker
from refbike.service.jobs.worker import Worker
from refbike.service.settings import Settings

log = logging.getLogger("refbike.jobs")


def main() -> None:
    """Run worker threads (``REFBIKE_JOBS_THREADS``) with every registered kind until SIGINT/SIGTERM."""
    settings = Settings()
    logging.basicConfig(level=settings.log_level.upper())
    engine = make_engine(settings.sqlalchemy_url)
    worker = Worker(make_sessionmaker(engine), settings.jobs_threads, settings.jobs_poll_seconds, settings=settings)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    worker.start()
    log.info("job worker %s running against %s", worker.name, engine.url.render_as_string(hide_password=True))
    try:
        stop.wait()
    except KeyboardInterrupt:
        pass
    finally:
        worker.stop()
        engine.dispose()


if __name__ == "__main__":
    main()
