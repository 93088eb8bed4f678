"""Reference designs tied to a plant revision, solved on save; revisions, restore, eigenvalues."""

from __future__ import annotations

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response
from sqlalchemy import select

from refbike.service.deps import DesignerUser, Reader, SessionDep
from refbike.service.design_store import design_fields, reference_system, restored_fields
from refbike.service.eigen_cache import eigen_response
from refbike.service.eigen_docs import eigen_doc
from refbike.service.schemas import MAX_ID, DesignIn, DesignOut, DesignRevisionOut, DesignSave, EigenOut, IdPath, Restore
from refbike.service.serializers import conflicts_as_problems, design_out, design_revision_out
from refbike.service.speed_grid import SPEEDS_HELP, parse_grid
from refbike.store import repositories as repo
from refbike.store.models import Design, DesignRevision

router = APIRouter(prefix="/designs", tags=["designs"])
_CONFLICT = {409: {"description": "Based on an outdated version; `current` holds the current revision"}}


@router.get("", response_model=list[DesignOut], summary="List reference designs")
def list_designs(_: Reader, db: SessionDep, bicycle_id: int | None = Query(default=None, ge=1, le=MAX_ID)) -> list[dict]:
    query = select(Design).order_by(Design.id)
    if bicycle_id is not None:
        query = query.where(Design.bicycle_id == bicycle_id)
    return [design_out(d) for d in db.scalars(query)]


@router.post("", response_model=DesignOut, status_code=201,
             summary="Create a reference design (solved against the plant revision; an infeasible one is kept with its report)")
def create_design(body: DesignIn, user: DesignerUser, db: SessionDep) -> dict:
    fields = design_fields(db, body.bicycle_id, body.plant_version, body.changes, body.dependent, body.solve_at, body.message)
    rev = repo.add_design(db, body.name, body.bicycle_id, fields, user.id)
    return design_out(repo.get_design(db, rev.design_id), rev)


@router.get("/{design_id}", response_model=DesignOut, summary="A design with its current revision")
def get_design(design_id: IdPath, _: Reader, db: SessionDep) -> dict:
    rev = repo.design_revision(db, design_id)
    return design_out(repo.get_design(db, design_id), rev)


@router.put("/{design_id}", response_model=DesignRevisionOut, summary="Save an edit as a new revision", responses=_CONFLICT)
def save_design(design_id: IdPath, body: DesignSave, user: DesignerUser, db: SessionDep) -> dict:
    design = repo.get_design(db, design_id)
    fields = design_fields(db, design.bicycle_id, body.plant_version, body.changes, body.dependent, body.solve_at, body.message)
    with conflicts_as_problems():
        return design_revision_out(repo.save_design_revision(db, design_id, body.base_version, fields, user.id, body.name))


@router.get("/{design_id}/revisions", response_model=list[DesignRevisionOut], summary="History, oldest first")
def list_revisions(design_id: IdPath, _: Reader, db: SessionDep) -> list[dict]:
    return [design_revision_out(r) for r in repo.design_revisions(db, design_id)]


@router.get("/{design_id}/revisions/{version}", response_model=DesignRevisionOut, summary="One revision")
def get_revision(design_id: IdPath, version: IdPath, _: Reader, db: SessionDep) -> dict:
    return design_revision_out(repo.design_revision(db, design_id, version))


@router.post("/{design_id}/restore", response_model=DesignRevisionOut, status_code=201,
             summary="Bring an old revision back as a new revision", responses=_CONFLICT)
def restore(design_id: IdPath, body: Restore, user: DesignerUser, db: SessionDep) -> dict:
    old = repo.design_revision(db, design_id, body.version)
    fields = restored_fields(old, body.message)
    with conflicts_as_problems():
        return design_revision_out(repo.save_design_revision(db, design_id, body.base_version, fields, user.id))


@router.get("/{design_id}/eigenvalues", response_model=EigenOut,
            summary="Eigenvalues of the solved reference bicycle over speed (contract: refbike eig)")
async def eigenvalues(request: Request, design_id: IdPath, _: Reader, db: SessionDep,
                      speeds: str = Query("0:10:101", description=SPEEDS_HELP, max_length=20000),
                      version: int | None = Query(default=None, ge=1, le=MAX_ID)) -> Response:
    # design revisions are immutable and name one immutable plant revision: the sweep of
    # (revision, grid) never changes, so it is served from the cache once computed
    rev_id, rev_version = repo.design_revision_id(db, design_id, version)
    grid = parse_grid(speeds)
    return await eigen_response(request.app.state.eigen_cache, ("design", design_id, rev_version, rev_id), grid,
                          lambda: eigen_doc(reference_system(db.get(DesignRevision, rev_id)), grid))
