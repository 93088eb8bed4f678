"""scripts/refresh-pins.py: every exact pin moves to the index's newest release, held ones stay."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("refresh_pins", ROOT / "scripts" / "refresh-pins.py")
refresh_pins = importlib.util.module_from_spec(spec)
spec.loader.exec_module(refresh_pins)


def test_pins_are_refreshed_and_held_ones_kept(tmp_path, monkeypatch, capsys) -> None:
    doc = tmp_path / "pyproject.toml"
    doc.write_text('dependencies = [\n  "numpy==2.0.0",\n  "psycopg[binary]==3.0.1",  # driver\n'
                   '  "httpx==0.28.1",  # hold: TestClient\n  "pyserial==3.5",\n]\n')
    newest = {"numpy": "2.4.6", "psycopg": "3.3.10", "httpx": "0.29.0", "pyserial": "3.5"}
    monkeypatch.setattr(refresh_pins, "PYPROJECT", doc)
    monkeypatch.setattr(refresh_pins, "latest", newest.get)
    assert refresh_pins.main(["x", "--check"]) == 1 and doc.read_text().count("2.0.0") == 1
    assert refresh_pins.main(["x"]) == 0
    assert doc.read_text() == ('dependencies = [\n  "numpy==2.4.6",\n  "psycopg[binary]==3.3.10",  # driver\n'
                               '  "httpx==0.28.1",  # hold: TestClient\n  "pyserial==3.5",\n]\n')
    assert refresh_pins.main(["x", "--check"]) == 0
    assert "every pin is current" in capsys.readouterr().out
