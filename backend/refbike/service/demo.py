"""Demo data for ``refbike serve --demo``: the benchmark bicycle, the thesis bicycle and its reference design."""

from __future__ import annotations

import json
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from refbike.service import auth
from refbike.service.demo_data import BENCHMARK, THESIS_DESIGN, THESIS_PLANT
from refbike.service.design_store import solve_design
from refbike.service.parameter_docs import parse_document
from refbike.service.settings import Settings
from refbike.store import repositories as repo
from refbike.store.models import Bicycle, Design, Device, User

__all__ = ["thesis_plant_document", "load_demo_data", "ensure_demo_admin", "DEMO_ADMIN"]

DEMO_ADMIN = "admin"
SIMULATED_BIKE = "simulated bike"

def thesis_plant_document() -> dict[str, Any]:
    """A fresh copy of the thesis bicycle shipped in the package (equal to ``shared``'s ``plant.json``)."""
    return json.loads(json.dumps(THESIS_PLANT))


def _bicycle(db: Session, doc: dict[str, Any], user_id: int | None) -> int:
    _, clean = parse_document(doc)
    found = db.scalar(select(Bicycle.id).where(Bicycle.name == clean["name"]))
    if found is not None:
        return found
    return repo.add_bicycle(db, clean, user_id, "demo data").bicycle_id


def load_demo_data(db: Session, user_id: int | None = None, simulated_bike_url: str | None = None) -> dict[str, int]:
    """Add the demo bicycles, design (and the simulated bike as a device) unless present; returns their ids."""
    bench_id = _bicycle(db, BENCHMARK, user_id)
    thesis_id = _bicycle(db, thesis_plant_document(), user_id)
    design_id = db.scalar(select(Design.id).where(Design.name == THESIS_DESIGN["name"]))
    if design_id is None:
        plant_rev = repo.bicycle_revision(db, thesis_id)
        plant, _ = parse_document(plant_rev.document)
        solved = solve_design(plant, THESIS_DESIGN["changes"], THESIS_DESIGN["dependent"], THESIS_DESIGN["solve_at"])
        solved.pop("suggestions", None)
        fields = {"plant_revision_id": plant_rev.id, "changes": THESIS_DESIGN["changes"], "dependent": THESIS_DESIGN["dependent"],
                  "solve_at": THESIS_DESIGN["solve_at"], "message": "thesis Table 3-1 reference", **solved}
        design_id = repo.add_design(db, THESIS_DESIGN["name"], thesis_id, fields, user_id).design_id
    ids = {"benchmark_bicycle": bench_id, "thesis_bicycle": thesis_id, "thesis_design": design_id}
    if simulated_bike_url is not None:
        device = db.scalar(select(Device).where(Device.name == SIMULATED_BIKE))
        if device is None:
            device = Device(name=SIMULATED_BIKE, serial_url=simulated_bike_url, version=1, created_by=user_id,
                            notes="the simulated bike that refbike serve --demo starts (python -m device_bridge.simbike)")
            db.add(device)
            db.commit()
        elif device.serial_url != simulated_bike_url:  # this start's bike listens elsewhere (its port was taken)
            device.serial_url = simulated_bike_url
            device.version += 1
            db.commit()
        ids["simulated_bike"] = device.id
    return ids


def ensure_demo_admin(db: Session, settings: Settings) -> tuple[str, str]:
    """Create (or re-key) the demo admin with a fresh random password; returns (name, password)."""
    password = auth.random_password()
    user = db.scalar(select(User).where(User.username == DEMO_ADMIN))
    if user is None:
        auth.create_user(db, settings, DEMO_ADMIN, password, "admin")
    else:
        user.password_hash = auth.hash_password(settings, password)
        user.active, user.role = True, "admin"
    db.commit()
    return DEMO_ADMIN, password
