"""Run the Alembic migrations of ``migrations/`` programmatically (``refbike serve`` and the tests)."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext

from refbike.service.db import make_engine

__all__ = ["MIGRATIONS_DIR", "alembic_config", "upgrade", "downgrade", "current_revision"]

#: ``migrations/``, shipped inside the package (``refbike/migrations`` links to the top-level folder)
MIGRATIONS_DIR = Path(str(files("refbike") / "migrations"))


def alembic_config(url: str) -> Config:
    """Alembic's configuration for ``url``, with the packaged migrations as its script location."""
    if not (MIGRATIONS_DIR / "env.py").is_file():
        raise RuntimeError(f"the package's migrations are missing (looked in {MIGRATIONS_DIR}); reinstall refbike")
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS_DIR))
    cfg.attributes["url"] = url
    return cfg


def upgrade(url: str, revision: str = "head") -> None:
    command.upgrade(alembic_config(url), revision)


def downgrade(url: str, revision: str) -> None:
    command.downgrade(alembic_config(url), revision)


def current_revision(url: str) -> str | None:
    engine = make_engine(url)
    try:
        with engine.connect() as conn:
            return MigrationContext.configure(conn).get_current_revision()
    finally:
        engine.dispose()
