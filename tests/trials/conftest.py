"""Fixtures for the trials tests: the shared thesis recordings beside the project root."""

from __future__ import annotations

from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[2] / ".." / "shared"
THESIS_DATA = SHARED / "data" / "sbw-thesis-2024"


@pytest.fixture(scope="session")
def thesis_dir() -> Path:
    """Folder of the thesis recordings (skips when the shared data is not beside the clone)."""
    if not (THESIS_DATA / "experiment.json").is_file():
        pytest.skip(f"shared thesis data not found at {THESIS_DATA}")
    return THESIS_DATA.resolve()


@pytest.fixture(scope="session")
def experiment(thesis_dir: Path):
    from refbike.trials.manifest import load_experiment

    return load_experiment(thesis_dir / "experiment.json")


@pytest.fixture(scope="session")
def recordings(experiment):
    """Every trial of the thesis experiment, read once per session."""
    from refbike.trials.reader import read_recording

    return {t.file: read_recording(t.file, metadata=t.metadata) for t in experiment.trials}
