"""The RefBike web service (FastAPI): parameter sets, reference designs, gain tables, devices,
trials, analyses, diagnoses and background jobs, with accounts and roles.

Run it
------
- ``refbike serve [--host H] [--port P] [--workers N] [--demo]``: migrates (``alembic upgrade
  head``) and serves. The database is ``DATABASE_URL`` (e.g. ``postgresql+psycopg://...``) or
  the embedded SQLite file ``$REFBIKE_DATA_DIR/refbike.db`` (default ``./data``). ``--demo`` adds
  the benchmark bicycle, the thesis bicycle and the thesis reference design, and (re)creates the
  account ``admin`` with a random password printed once.
- ``refbike users create NAME --role admin`` makes the first admin (no default credentials).
- ``docker compose up`` (``docker-compose.yml``): PostgreSQL, the service, a job worker
  (``python -m refbike.service.jobs``).
- Settings: :class:`refbike.service.settings.Settings` (``REFBIKE_*`` environment variables).

Roles (``refbike.service.auth.PERMISSIONS``)
------------------------------------------
viewer reads everything; reviewer also uploads and reviews trials, runs analyses and diagnoses;
designer also edits bicycles and reference designs, stores gain tables, manages devices, pushes
gains and runs studies; admin may do all that and manages accounts. Browser sessions use an
HttpOnly SameSite=Strict cookie plus a CSRF token (``X-CSRF-Token``); scripts use bearer tokens.

The API is under ``/api`` and documented at ``/docs`` (OpenAPI at ``/openapi.json``). Errors are
RFC 9457 problem documents whose ``field`` names the field at fault; saving over an outdated
revision answers 409 with the current revision in ``current``.
"""
