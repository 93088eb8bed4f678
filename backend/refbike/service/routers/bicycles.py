"""Bicycles and their parameter sets as immutable revisions: history, diff, restore, eigenvalues."""

from __future__ import annotations

import re

from fastapi import APIRouter, Query, Request
from fastapi.responses import PlainTextResponse, Response
from sqlalchemy import select

from refbike.dynamics.feasibility import check_feasibility
from refbike.dynamics.parameters import parameter_set_from_benchmark_txt, parameter_set_from_dict
from refbike.service.deps import DesignerUser, Reader, SessionDep
from refbike.service.eigen_cache import eigen_response
from refbike.service.eigen_docs import eigen_doc
from refbike.service.parameter_docs import parse_bicycle_document, parse_document
from refbike.service.problems import Problem
from refbike.service.schemas import (
    MAX_ID,
    BicycleIn,
    BicycleOut,
    BicycleRevisionOut,
    EigenOut,
    IdPath,
    ParameterSetDoc,
    Restore,
    RevisionSave,
    Strict,
)
from refbike.service.serializers import bicycle_out, bicycle_revision_out, conflicts_as_problems
from refbike.service.speed_grid import SPEEDS_HELP, parse_grid
from refbike.store import repositories as repo
from refbike.store.models import Bicycle, BicycleRevision

router = APIRouter(prefix="/bicycles", tags=["bicycles"])

_CONFLICT = {409: {"description": "Based on an outdated version; `current` holds the current revision"}}


@router.get("", response_model=list[BicycleOut], summary="List bicycles")
def list_bicycles(_: Reader, db: SessionDep) -> list[dict]:
    return [bicycle_out(b) for b in db.scalars(select(Bicycle).order_by(Bicycle.id))]


class CheckIn(Strict):
    document: ParameterSetDoc


@router.post("/check", summary="Check a parameter set while it is edited: refused values (422 naming the field) "
             "and the physical constraints it breaks, each with the parameters it involves")
def check_bicycle(body: CheckIn, _: Reader) -> dict:
    params, _doc = parse_document(body.document.model_dump())
    report = check_feasibility(params)
    names = set(params.values)
    return {"feasible": report.feasible, "checked": report.checked, "skipped": report.skipped,
            "warnings": [{"constraint": v.constraint, "margin": v.margin, "message": v.message,
                          "impossible": v.constraint.split(".")[0] in IMPOSSIBLE,
                          "parameters": [n for n in re.findall(r"\b[A-Za-z]+\b", v.message) if n in names]}
                         for v in report.violations]}


#: constraints no real bicycle can break (the others flag a suspicious measurement)
IMPOSSIBLE = {"mass_positive", "inertia_positive"}


@router.post("", response_model=BicycleOut, status_code=201, summary="Add a bicycle (its first revision)")
def create_bicycle(body: BicycleIn, user: DesignerUser, db: SessionDep) -> dict:
    if (body.document is None) == (body.benchmark_txt is None):
        raise Problem(422, "Invalid request", "give exactly one of document and benchmark_txt", "document")
    if body.document is not None:
        _, doc, warnings = parse_bicycle_document(body.document.model_dump())
    else:
        txt = parameter_set_from_benchmark_txt(body.benchmark_txt, name=body.name or "imported bicycle").to_dict()
        _, doc, warnings = parse_bicycle_document(txt)
    rev = repo.add_bicycle(db, doc, user.id, body.message)
    return {**bicycle_out(repo.get_bicycle(db, rev.bicycle_id), rev), "warnings": warnings}


@router.get("/{bicycle_id}", response_model=BicycleOut, summary="A bicycle with its current revision")
def get_bicycle(bicycle_id: IdPath, _: Reader, db: SessionDep) -> dict:
    rev = repo.bicycle_revision(db, bicycle_id)
    return bicycle_out(repo.get_bicycle(db, bicycle_id), rev)


@router.put("/{bicycle_id}", response_model=BicycleRevisionOut, summary="Save an edit as a new revision",
            responses=_CONFLICT)
def save_bicycle(bicycle_id: IdPath, body: RevisionSave, user: DesignerUser, db: SessionDep) -> dict:
    _, doc, warnings = parse_bicycle_document(body.document.model_dump())
    with conflicts_as_problems():
        rev = repo.save_bicycle_revision(db, bicycle_id, body.base_version, doc, user.id, body.message)
    return {**bicycle_revision_out(rev), "warnings": warnings}


@router.get("/{bicycle_id}/revisions", response_model=list[BicycleRevisionOut], summary="History, oldest first")
def list_revisions(bicycle_id: IdPath, _: Reader, db: SessionDep) -> list[dict]:
    return [bicycle_revision_out(r) for r in repo.bicycle_revisions(db, bicycle_id)]


@router.get("/{bicycle_id}/revisions/{version}", response_model=BicycleRevisionOut, summary="One revision")
def get_revision(bicycle_id: IdPath, version: IdPath, _: Reader, db: SessionDep) -> dict:
    return bicycle_revision_out(repo.bicycle_revision(db, bicycle_id, version))


@router.get("/{bicycle_id}/revisions/{version}/benchmark.txt", response_class=PlainTextResponse,
            summary="One revision as BicycleParameters' Benchmark.txt")
def get_revision_txt(bicycle_id: IdPath, version: IdPath, _: Reader, db: SessionDep) -> PlainTextResponse:
    rev = repo.bicycle_revision(db, bicycle_id, version)
    return PlainTextResponse(parameter_set_from_dict(rev.document).to_benchmark_txt())


@router.get("/{bicycle_id}/diff", summary="What changed between two revisions")
def diff(bicycle_id: IdPath, _: Reader, db: SessionDep,
         from_version: int = Query(alias="from", ge=1, le=MAX_ID), to_version: int | None = Query(default=None, alias="to", ge=1, le=MAX_ID)) -> dict:
    a = repo.bicycle_revision(db, bicycle_id, from_version)
    b = repo.bicycle_revision(db, bicycle_id, to_version)
    return {"bicycle_id": bicycle_id, "from": a.version, "to": b.version, "changes": repo.document_diff(a.document, b.document)}


@router.post("/{bicycle_id}/restore", response_model=BicycleRevisionOut, status_code=201,
             summary="Bring an old revision back as a new revision", responses=_CONFLICT)
def restore(bicycle_id: IdPath, body: Restore, user: DesignerUser, db: SessionDep) -> dict:
    old = repo.bicycle_revision(db, bicycle_id, body.version)
    message = body.message or f"restored version {old.version}"
    with conflicts_as_problems():
        rev = repo.save_bicycle_revision(db, bicycle_id, body.base_version, dict(old.document), user.id, message,
                                         restored_from=old.version)
    return bicycle_revision_out(rev)


@router.get("/{bicycle_id}/eigenvalues", response_model=EigenOut, summary="Open-loop eigenvalues over speed (contract: refbike eig)")
async def eigenvalues(request: Request, bicycle_id: IdPath, _: Reader, db: SessionDep,
                      speeds: str = Query("0:10:101", description=SPEEDS_HELP, max_length=20000),
                      version: int | None = Query(default=None, ge=1, le=MAX_ID)) -> Response:
    rev_id, rev_version = repo.bicycle_revision_id(db, bicycle_id, version)  # immutable: cached per (revision, grid)
    grid = parse_grid(speeds)
    return await eigen_response(request.app.state.eigen_cache, ("bicycle", bicycle_id, rev_version, rev_id), grid,
                          lambda: eigen_doc(parameter_set_from_dict(db.get(BicycleRevision, rev_id).document), grid))
