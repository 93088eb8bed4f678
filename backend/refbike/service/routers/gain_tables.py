"""Immutable gain tables: content hash, speed grid; CSV, JSON and C-header downloads."""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Response
from sqlalchemy import select

from refbike.service import gain_table_store as store
from refbike.service.deps import DesignerUser, Reader, SessionDep
from refbike.service.design_loading import solve_revision
from refbike.service.errors import Invalid
from refbike.service.filenames import content_disposition
from refbike.service.schemas import GainTableFromDesignIn, GainTableIn, GainTableOut, IdPath
from refbike.service.serializers import gain_table_out
from refbike.store import repositories as repo
from refbike.store.models import StoredGainTable

router = APIRouter(prefix="/gain-tables", tags=["gain tables"])


@router.get("", response_model=list[GainTableOut], summary="List gain tables")
def list_tables(_: Reader, db: SessionDep) -> list[dict]:
    return [gain_table_out(g) for g in db.scalars(select(StoredGainTable).order_by(StoredGainTable.id))]


@router.post("", response_model=GainTableOut, status_code=201,
             summary="Store a gain table as given (the same numbers twice give the stored table back, 200)",
             responses={200: {"description": "An identical table is already stored", "model": GainTableOut}})
def create_table(body: GainTableIn, user: DesignerUser, db: SessionDep, response: Response) -> dict:
    store.check_numbers(body.speeds, body.F_total, body.G)

    def design_revision_id() -> int | None:
        if body.design_id is not None:
            return repo.design_revision(db, body.design_id, body.design_version).id
        if body.design_version is not None:
            raise Invalid("design_version needs design_id", "design_version")
        return None

    row, created = store.store_table(db, user.id, body.name, body.speeds, body.F_total, body.G, body.notes, design_revision_id)
    response.status_code = 201 if created else 200
    return gain_table_out(row)


@router.post("/from-design", response_model=GainTableOut, status_code=201,
             summary="Compute and store the firmware table of a design (grid refined until the closed-loop weave is "
                     "within the tolerance of the exact gains over v_min-v_max)")
def create_table_from_design(body: GainTableFromDesignIn, user: DesignerUser, db: SessionDep, response: Response) -> dict:
    if not body.v_min < body.v_max:
        raise Invalid(f"v_min {body.v_min} must be below v_max {body.v_max}", "v_min")
    rev = repo.design_revision(db, body.design_id, body.design_version)
    numbers, note = store.table_numbers_for_design(solve_revision(rev), body.v_min, body.v_max, body.tolerance)
    row, created = store.store_table(db, user.id, body.name, numbers.speeds, numbers.F_total, numbers.G,
                                     "\n".join(filter(None, [note, body.notes])), lambda: rev.id)
    response.status_code = 201 if created else 200
    return gain_table_out(row)


@router.get("/{table_id}", response_model=GainTableOut, summary="One gain table")
def get_table(table_id: IdPath, _: Reader, db: SessionDep) -> dict:
    return gain_table_out(store.load_table(db, table_id))


@router.get("/{table_id}/download/{fmt}", summary="Download as CSV, JSON (with the compensation block) or a C header",
            responses={200: {"content": {"text/csv": {}, "application/json": {}, "text/x-c": {}}}})
def download(table_id: IdPath, fmt: Literal["csv", "json", "h"], _: Reader, db: SessionDep) -> Response:
    out = store.download(store.load_table(db, table_id), fmt)
    return Response(out.body, media_type=out.media_type, headers={"Content-Disposition": content_disposition(out.filename),
                                                                  "ETag": out.etag})
