"""Reading a diagnosis report file for the commands that build on one (compensate, validate)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from refbike.cli import CliError

#: a report is a few hundred kB at most; refuse anything far larger before parsing it
MAX_REPORT_BYTES = 20_000_000


def load_report(path: str) -> dict[str, Any]:
    """The report of ``refbike diagnose --json`` from ``path``; CliError naming the file otherwise."""
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_REPORT_BYTES:
            raise CliError(f"{path}: {size} bytes is too large for a diagnosis report")
        doc = json.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise CliError(f"{path}: cannot read the report ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CliError(f"{path}: not a JSON diagnosis report ({exc})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("ranking"), list):
        raise CliError(f"{path}: not a diagnosis report (no 'ranking' list)")
    return doc
