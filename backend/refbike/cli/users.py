"""``refbike users``: create and list accounts (the first admin comes from here)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

__all__ = ["register", "run"]


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("users", help="create and list accounts of the web service",
                              description="Manage accounts in the service's database (DATABASE_URL or the embedded SQLite file).")
    sub = p.add_subparsers(dest="users_command", required=True, metavar="ACTION")
    c = sub.add_parser("create", help="create an account; prints a random password unless --password-stdin")
    c.add_argument("username")
    c.add_argument("--role", required=True, choices=["admin", "designer", "reviewer", "viewer"])
    c.add_argument("--password-stdin", action="store_true", help="read the password from the first line of stdin")
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=run)
    ls = sub.add_parser("list", help="list accounts")
    ls.add_argument("--json", action="store_true")
    ls.set_defaults(func=run)
    p.add_argument("--json", action="store_true")


def run(args: argparse.Namespace) -> dict | None:
    from sqlalchemy import func, select

    from refbike.service import auth
    from refbike.service.db import make_engine, make_sessionmaker
    from refbike.service.migrate import upgrade
    from refbike.service.settings import Settings
    from refbike.store.models import User

    settings = Settings()
    url = settings.sqlalchemy_url
    upgrade(url)
    engine = make_engine(url)
    try:
        with make_sessionmaker(engine)() as db:
            if args.users_command == "list":
                users = db.scalars(select(User).order_by(User.id))
                return {"users": [{"id": u.id, "username": u.username, "role": u.role, "active": u.active} for u in users]}
            if db.scalar(select(User.id).where(func.lower(User.username) == args.username.lower())) is not None:
                raise ValueError(f"username: {args.username!r} already exists")
            generated = not args.password_stdin
            password = auth.random_password() if generated else sys.stdin.readline().rstrip("\r\n")
            user = auth.create_user(db, settings, args.username, password, args.role)
            db.commit()
            out: dict[str, Any] = {"id": user.id, "username": user.username, "role": user.role}
            if generated:
                out["password"] = password  # printed once; only its hash is stored
            return out
    finally:
        engine.dispose()
