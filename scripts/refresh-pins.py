#!/usr/bin/env python3
"""Refresh the exact pins of pyproject.toml to the newest releases on the package index.

    python scripts/refresh-pins.py           # rewrite the pins (then: make install && make test)
    python scripts/refresh-pins.py --check   # list outdated pins; exit 1 if any

Every ``"name[extras]==version"`` line is asked of ``pip index versions``. A line whose comment
says ``hold:`` (with the reason) keeps its pin. Uses the pip of the Python running it.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"
PIN = re.compile(r'^(?P<lead>\s*")(?P<name>[A-Za-z0-9_.-]+)(?P<extras>\[[^\]]*\])?==(?P<version>[^"]+)(?P<tail>".*)$')


def latest(name: str) -> str | None:
    run = subprocess.run([sys.executable, "-m", "pip", "index", "versions", name, "--disable-pip-version-check"],
                         capture_output=True, text=True)
    m = re.match(rf"^{re.escape(name)} \(([^)]+)\)", run.stdout, re.IGNORECASE)
    return m.group(1) if m else None


def main(argv: list[str]) -> int:
    check = "--check" in argv[1:]
    lines = PYPROJECT.read_text().splitlines(keepends=True)
    changed = []
    for i, line in enumerate(lines):
        m = PIN.match(line.rstrip("\n"))
        if not m or "hold:" in m["tail"]:
            continue
        new = latest(m["name"])
        if new is None:
            print(f"{m['name']}: not found on the index, kept at {m['version']}", file=sys.stderr)
        elif new != m["version"]:
            changed.append(f"{m['name']} {m['version']} -> {new}")
            lines[i] = f"{m['lead']}{m['name']}{m['extras'] or ''}=={new}{m['tail']}\n"
    print("\n".join(changed) if changed else "every pin is current")
    if check:
        return 1 if changed else 0
    PYPROJECT.write_text("".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
