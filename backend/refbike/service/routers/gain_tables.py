"""Immutable gain tables: content hash, speed grid; CSV, JSON and C-header downloads."""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import Literal

from fastapi import APIRouter, Response
from sqlalchemy import select

from refbike.service.deps import DesignerUser, Reader, SessionDep
from refbike.service.design_loading import solve_revision
from refbike.service.filenames import content_disposition
from refbike.service.gain_table_store import c_header, csv_text, gain_table_for_design, gain_table_hash
from refbike.service.problems import Problem
from refbike.service.schemas import DEVICE_MAX_ROWS, GainTableFromDesignIn, GainTableIn, GainTableOut, IdPath
from refbike.service.serializers import gain_table_out
from refbike.store import repositories as repo
from refbike.store.models import StoredGainTable
from refbike.store.repositories import NotFound

router = APIRouter(prefix="/gain-tables", tags=["gain tables"])


def _validate(body: GainTableIn) -> None:
    n = len(body.speeds)
    for name, rows, width in (("F_total", body.F_total, 4), ("G", body.G, 2)):
        if len(rows) != n:
            raise Problem(422, "Invalid gain table", f"{name} has {len(rows)} rows for {n} speeds", name)
        for i, row in enumerate(rows):
            if len(row) != width:
                raise Problem(422, "Invalid gain table", f"{name}[{i}] has {len(row)} values, expected {width}", f"{name}.{i}")
            if not all(math.isfinite(x) for x in row):
                raise Problem(422, "Invalid gain table", f"{name}[{i}] is not finite", f"{name}.{i}")
    if not all(math.isfinite(v) for v in body.speeds) or any(b <= a for a, b in zip(body.speeds, body.speeds[1:])):
        raise Problem(422, "Invalid gain table", "speeds must be finite and strictly increasing", "speeds")


@router.get("", response_model=list[GainTableOut], summary="List gain tables")
def list_tables(_: Reader, db: SessionDep) -> list[dict]:
    return [gain_table_out(g) for g in db.scalars(select(StoredGainTable).order_by(StoredGainTable.id))]


@router.post("", response_model=GainTableOut, status_code=201,
             summary="Store a gain table as given (the same numbers twice give the stored table back, 200)",
             responses={200: {"description": "An identical table is already stored", "model": GainTableOut}})
def create_table(body: GainTableIn, user: DesignerUser, db: SessionDep, response: Response) -> dict:
    _validate(body)

    def design_revision_id() -> int | None:
        if body.design_id is not None:
            return repo.design_revision(db, body.design_id, body.design_version).id
        if body.design_version is not None:
            raise Problem(422, "Invalid request", "design_version needs design_id", "design_version")
        return None

    return _store(db, response, user.id, body.name, body.speeds, body.F_total, body.G, body.notes, design_revision_id)


@router.post("/from-design", response_model=GainTableOut, status_code=201,
             summary="Compute and store the firmware table of a design (grid refined until the closed-loop weave is "
                     "within the tolerance of the exact gains over v_min-v_max)")
def create_table_from_design(body: GainTableFromDesignIn, user: DesignerUser, db: SessionDep, response: Response) -> dict:
    if not body.v_min < body.v_max:
        raise Problem(422, "Invalid request", f"v_min {body.v_min} must be below v_max {body.v_max}", "v_min")
    rev = repo.design_revision(db, body.design_id, body.design_version)
    design = solve_revision(rev)
    try:
        numbers = gain_table_for_design(design, body.v_min, body.v_max, body.tolerance)
    except ValueError as exc:
        raise Problem(422, "Invalid request", str(exc), "tolerance") from None
    if len(numbers.speeds) > DEVICE_MAX_ROWS:
        raise Problem(422, "Gain table too long", f"the table needs {len(numbers.speeds)} speeds for this tolerance; the device "
                      f"holds {DEVICE_MAX_ROWS}: loosen the tolerance or narrow v_min-v_max", "tolerance")
    note = (f"computed from design {body.design_id} v{rev.version}: weave within {numbers.weave_error_bound:.2%} of the exact "
            f"gains over {body.v_min:g}-{body.v_max:g} m/s")
    return _store(db, response, user.id, body.name, numbers.speeds, numbers.F_total, numbers.G,
                  "\n".join(filter(None, [note, body.notes])), lambda: rev.id)


def _store(db, response: Response, user_id: int, name: str, speeds, F_total, G, notes: str | None,
           design_revision_id: Callable[[], int | None]) -> dict:
    """Store a gain table, or answer 200 with the identical one already stored.

    Tables are immutable and identified by their content hash, so the same numbers twice give the
    stored table back; ``design_revision_id`` is asked only for a new table.
    """
    speeds = [float(v) for v in speeds]
    F = [[float(x) for x in row] for row in F_total]
    G = [[float(x) for x in row] for row in G]
    digest = gain_table_hash(speeds, F, G)
    existing = db.scalar(select(StoredGainTable).where(StoredGainTable.content_hash == digest))
    if existing is not None:
        response.status_code = 200
        return gain_table_out(existing)
    row = StoredGainTable(name=name, content_hash=digest, design_revision_id=design_revision_id(), speeds=speeds, F_total=F,
                    G=G, notes=notes, created_by=user_id)
    db.add(row)
    db.commit()
    return gain_table_out(db.get(StoredGainTable, row.id))


def _table(db, table_id: int) -> StoredGainTable:
    row = db.get(StoredGainTable, table_id)
    if row is None:
        raise NotFound(f"no gain table {table_id}", "table_id")
    return row


@router.get("/{table_id}", response_model=GainTableOut, summary="One gain table")
def get_table(table_id: IdPath, _: Reader, db: SessionDep) -> dict:
    return gain_table_out(_table(db, table_id))


@router.get("/{table_id}/download/{fmt}", summary="Download as CSV, JSON or a C header",
            responses={200: {"content": {"text/csv": {}, "application/json": {}, "text/x-c": {}}}})
def download(table_id: IdPath, fmt: Literal["csv", "json", "h"], _: Reader, db: SessionDep) -> Response:
    row = _table(db, table_id)
    stem = f"gain-table-{row.id}-{row.content_hash[:12]}"
    if fmt == "csv":
        body, media = csv_text(row.speeds, row.F_total, row.G), "text/csv"
    elif fmt == "json":
        body = json.dumps({"name": row.name, "content_hash": row.content_hash, "speeds": row.speeds,
                           "F_total": row.F_total, "G": row.G}, indent=1)
        media = "application/json"
    else:
        body, media = c_header(row.name, row.content_hash, row.speeds, row.F_total, row.G), "text/x-c"
    return Response(body, media_type=media, headers={"Content-Disposition": content_disposition(f"{stem}.{fmt}"),
                                                     "ETag": f'"{row.content_hash}"'})
