"""The one settings class of the web service (environment prefix ``REFBIKE_``, plus ``DATABASE_URL``).

There are no secrets to default: sessions and API tokens are random server-side tokens, so the
service holds no signing key, and no account exists until ``refbike users create`` (or the demo
mode of ``refbike serve``) makes one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import AliasChoices, Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from device_bridge.url_policy import DEFAULT_HOSTS, DEFAULT_PATH_PATTERNS, UrlPolicy

__all__ = ["Settings", "default_sqlite_url"]


def default_sqlite_url(data_dir: Path | str = "data") -> str:
    """The embedded database: a SQLite file in the data folder."""
    return f"sqlite:///{Path(data_dir).resolve() / 'refbike.db'}"


class Settings(BaseSettings):
    """Configuration of the RefBike web service.

    Every field can be set from the environment as ``REFBIKE_<FIELD>``; the database URL also
    from the conventional ``DATABASE_URL``.
    """

    model_config = SettingsConfigDict(env_prefix="REFBIKE_", extra="ignore")

    data_dir: Path = Path("data")
    database_url: str | None = Field(
        default=None, validation_alias=AliasChoices("DATABASE_URL", "REFBIKE_DATABASE_URL", "database_url")
    )
    #: mark cookies Secure (the demo turns it off: it serves plain http on loopback)
    cookie_secure: bool = True
    session_hours: float = Field(default=12.0, gt=0)
    #: failed logins allowed per (user name, client address) within the window; a client may fail
    #: 4x as often over all user names, and a user name 10x as often over all addresses
    login_max_failures: int = Field(default=5, ge=1)
    #: failed logins of one user name over all addresses before that name backs off (slower,
    #: so that locking a victim out takes many addresses, not five guesses)
    login_user_max_failures: int = Field(default=50, ge=1)
    login_window_seconds: float = Field(default=300.0, gt=0)
    #: argon2id cost (the defaults are argon2-cffi's RFC 9106 "low memory" profile)
    argon2_time_cost: int = Field(default=3, ge=1)
    argon2_memory_kib: int = Field(default=65536, ge=8)
    #: run background jobs in this process (threads polling the jobs table); off when a
    #: separate worker (``python -m refbike.service.jobs``) does them
    jobs_in_process: bool = True
    jobs_threads: int = Field(default=1, ge=1, le=16)
    jobs_poll_seconds: float = Field(default=0.5, gt=0)
    #: a running job's lease: its worker renews it every third of this; a job whose lease runs out
    #: (the worker was killed) is failed or requeued by the next worker or request that looks
    jobs_lease_seconds: float = Field(default=30.0, ge=0.5, le=3600)
    #: the Dask scheduler studies run on (``tcp://host:8786``); none: a local cluster of ``dask_workers``
    dask_scheduler: str | None = Field(default=None, max_length=500)
    dask_workers: int = Field(default=2, ge=1, le=32)
    #: largest recording upload (multipart body), bytes
    max_upload_bytes: int = Field(default=64 * 1024 * 1024, gt=0)
    #: largest body of every other request (JSON), bytes
    max_json_bytes: int = Field(default=2 * 1024 * 1024, gt=0)
    #: hosts ``socket://`` and ``rfc2217://`` devices may be on (``device_bridge.url_policy``);
    #: from the environment as a JSON list
    device_hosts: list[str] = Field(default_factory=lambda: list(DEFAULT_HOSTS))
    #: full-match regular expressions of the serial device paths that may be registered
    device_path_patterns: list[str] = Field(default_factory=lambda: list(DEFAULT_PATH_PATTERNS))
    #: allow ``loop://`` devices (pyserial's echo port): tests only
    device_allow_loop: bool = False
    #: client addresses of reverse proxies whose ``X-Forwarded-For`` is believed; empty: none is
    trusted_proxies: list[str] = Field(default_factory=list)
    #: serve ``/docs`` and ``/openapi.json`` without logging in
    docs_public: bool = False
    #: bytes of eigenvalue responses of (immutable) revisions kept per process; 0 turns the cache off
    eigen_cache_bytes: int = Field(default=32 * 1024 * 1024, ge=0)
    log_level: Literal["debug", "info", "warning", "error"] = "info"

    @field_validator("database_url")
    @classmethod
    def _normalise_url(cls, value: str | None) -> str | None:
        if not value:
            return None
        # "postgres://" and "postgresql://" (as Heroku-style hosts give them) use psycopg 3 here
        for prefix in ("postgres://", "postgresql://"):
            if value.startswith(prefix):
                return "postgresql+psycopg://" + value[len(prefix):]
        return value

    def device_url_policy(self) -> UrlPolicy:
        """The device URLs that may be registered and opened."""
        return UrlPolicy(tuple(self.device_hosts), self.device_allow_loop, tuple(self.device_path_patterns))

    @property
    def sqlalchemy_url(self) -> str:
        """The database URL in use: ``DATABASE_URL`` or the embedded SQLite file."""
        return self.database_url or default_sqlite_url(self.data_dir)
