"""Fixtures of the service tests: every database-backed test runs on SQLite and on PostgreSQL.

``svc_support.py`` says how each test gets its database (a savepoint rolled back per test, a world
seeded once per module, or a database of its own).
"""

from svc_support import database, db_connection, db_url, env, migrated_url, world  # noqa: F401  (fixtures)
