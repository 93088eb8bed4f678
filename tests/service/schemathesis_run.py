"""Longer schemathesis run against the OpenAPI schema: every operation, as the admin, no 5xx allowed.

    .venv/bin/python tests/service/schemathesis_run.py [EXAMPLES_PER_OPERATION]   (default 100)

It runs ``test_schemathesis.py`` with more examples (in process, over ASGI, on a fresh SQLite file
seeded with one of each resource); the suite itself runs the same test with 4 examples. Needs
``schemathesis`` (see the project's test dependencies). Exit status 0 = no server error found.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

if __name__ == "__main__":
    os.environ["REFBIKE_FUZZ_EXAMPLES"] = sys.argv[1] if len(sys.argv) > 1 else "100"
    here = Path(__file__).resolve().parent
    sys.exit(pytest.main([str(here / "test_schemathesis.py"), "-q", "-p", "no:warnings", "-p", "no:cacheprovider"]))
