"""Fixtures of the service tests: every database-backed test runs on SQLite and on PostgreSQL.

See ``svc_support.py`` for how PostgreSQL tests are isolated (a schema per test, dropped after).
"""

from svc_support import db_url, env, migrated_url  # noqa: F401  (fixtures)
