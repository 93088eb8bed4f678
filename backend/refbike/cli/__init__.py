"""The ``refbike`` command line (contract: ``shared/spec/contracts.md`` section 3).

Each sub-command lives in its own module of this package and exposes ``register(subparsers)``,
which adds its parser and sets ``func`` to a callable ``(args) -> dict``. The returned dict is
printed as one JSON document with ``--json`` and as readable text otherwise. Errors print one line
naming the file, line or field at fault on stderr and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
from collections.abc import Sequence
from typing import Any

__all__ = ["main", "build_parser", "CliError"]

#: sub-command modules, in the order ``refbike --help`` lists them
COMMAND_MODULES: tuple[str, ...] = ("serve", "eig", "design", "gains", "analyze", "diagnose", "compensate", "validate", "users")


class CliError(Exception):
    """A user-facing error: bad arguments or a bad input file."""


def _jsonable(value: Any) -> Any:
    """Replace non-finite floats by None so the output is strict JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "tolist"):
        return _jsonable(value.tolist())
    return value


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every available sub-command."""
    parser = argparse.ArgumentParser(prog="refbike", description="RefBike: model matching for a steer-by-wire bicycle")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            module = importlib.import_module(f"refbike.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"refbike.cli.{name}":
                continue  # command not built yet
            raise
        module.register(sub)
    return parser


def _print_text(result: dict[str, Any]) -> None:
    for key, value in result.items():
        print(f"{key}: {json.dumps(_jsonable(value))}")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``refbike`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        result = args.func(args)
    except (CliError, ValueError, OSError, KeyError) as exc:
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
        print(f"refbike {args.command}: error: {message}", file=sys.stderr)
        return 2
    if result is None:
        return 0
    if getattr(args, "json", False):
        json.dump(_jsonable(result), sys.stdout, allow_nan=False)
        sys.stdout.write("\n")
    else:
        _print_text(result)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
