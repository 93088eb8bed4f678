"""Repository functions: versioned saves that refuse to overwrite, diffs, lookups.

A save names the version it was based on. The parent's ``head_version`` is moved with a conditional
UPDATE (``WHERE head_version = base``) and the new revision row has a unique (parent, version), so
of two concurrent writers based on the same version exactly one wins and the other gets
:class:`VersionConflict` carrying the current revision: no update is lost, none overwritten.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import bindparam, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from refbike.store.models import Bicycle, BicycleRevision, Design, DesignRevision

__all__ = [
    "VersionConflict", "NotFound", "get_bicycle", "bicycle_revision", "bicycle_revisions",
    "add_bicycle", "save_bicycle_revision", "document_diff", "get_design", "design_revision",
    "design_revisions", "add_design", "save_design_revision", "bicycle_revision_id", "design_revision_id",
]


class NotFound(LookupError):
    def __init__(self, what: str, field: str | None = None) -> None:
        super().__init__(what)
        self.field = field


class VersionConflict(Exception):
    """The save was based on an outdated version; ``current`` is the head revision now."""

    def __init__(self, current: Any, base_version: int) -> None:
        super().__init__(f"based on version {base_version}, but the current version is {current.version}")
        self.current = current
        self.base_version = base_version


def get_bicycle(db: Session, bicycle_id: int) -> Bicycle:
    bike = db.get(Bicycle, bicycle_id)
    if bike is None:
        raise NotFound(f"no bicycle {bicycle_id}", "bicycle_id")
    return bike


def _revision(db: Session, model: Any, parent_key: Any, parent_id: int, head: int, version: int | None, what: str) -> Any:
    """One revision of a versioned resource (the head when ``version`` is None), or NotFound naming the version."""
    want = head if version is None else version
    rev = db.scalar(select(model).where(parent_key == parent_id, model.version == want))
    if rev is None:
        raise NotFound(f"{what} {parent_id} has no version {want}", "version")
    return rev


def bicycle_revision(db: Session, bicycle_id: int, version: int | None = None) -> BicycleRevision:
    bike = get_bicycle(db, bicycle_id)
    return _revision(db, BicycleRevision, BicycleRevision.bicycle_id, bicycle_id, bike.head_version, version, "bicycle")


_REVISION_ID_STATEMENTS: dict[tuple[Any, bool], Any] = {}


def _revision_id_statement(parent: Any, model: Any, parent_key: Any, head: bool) -> Any:
    """The (head version, revision id, revision version) query of one resource, built once.

    Built once and reused with bound parameters: constructing and cache-keying a select costs
    more than running it on an indexed table, and the eigenvalue routes run it on every request.
    """
    key = (model, head)
    stmt = _REVISION_ID_STATEMENTS.get(key)
    if stmt is None:
        want = parent.head_version if head else bindparam("version")
        stmt = (select(parent.head_version, model.id, model.version).select_from(parent)
                .outerjoin(model, (parent_key == parent.id) & (model.version == want))
                .where(parent.id == bindparam("parent_id")))
        _REVISION_ID_STATEMENTS[key] = stmt
    return stmt


def _revision_id(db: Session, parent: Any, model: Any, parent_key: Any, parent_id: int, version: int | None, what: str,
                 field: str) -> tuple[int, int]:
    """(id, version) of one revision (the head when ``version`` is None) in one indexed query; NotFound as :func:`_revision`."""
    stmt = _revision_id_statement(parent, model, parent_key, version is None)
    params = {"parent_id": parent_id} if version is None else {"parent_id": parent_id, "version": version}
    row = db.connection().execute(stmt, params).first()  # plain columns: no ORM loading
    if row is None:
        raise NotFound(f"no {what} {parent_id}", field)
    if row[1] is None:
        raise NotFound(f"{what} {parent_id} has no version {row[0] if version is None else version}", "version")
    return row[1], row[2]


def bicycle_revision_id(db: Session, bicycle_id: int, version: int | None = None) -> tuple[int, int]:
    """(id, version) of a bicycle's revision (immutable, so a key for results derived from it)."""
    return _revision_id(db, Bicycle, BicycleRevision, BicycleRevision.bicycle_id, bicycle_id, version, "bicycle", "bicycle_id")


def bicycle_revisions(db: Session, bicycle_id: int) -> list[BicycleRevision]:
    get_bicycle(db, bicycle_id)
    return list(db.scalars(select(BicycleRevision).where(BicycleRevision.bicycle_id == bicycle_id).order_by(BicycleRevision.version)))


def add_bicycle(db: Session, document: dict[str, Any], user_id: int | None, message: str = "") -> BicycleRevision:
    bike = Bicycle(name=document.get("name") or "unnamed bicycle", head_version=1, created_by=user_id)
    db.add(bike)
    db.flush()
    rev = BicycleRevision(bicycle_id=bike.id, version=1, document=document, message=message, created_by=user_id)
    db.add(rev)
    db.commit()
    return rev


def _advance(db: Session, model: Any, parent_id: int, base_version: int, current: Any) -> None:
    """Move the parent's head from ``base_version`` to ``base_version + 1`` or raise the conflict."""
    db.rollback()  # end any read snapshot so the conditional update sees committed data
    moved = db.execute(
        update(model).where(model.id == parent_id, model.head_version == base_version).values(head_version=base_version + 1)
    ).rowcount
    if moved != 1:
        db.rollback()
        raise VersionConflict(current(), base_version)


def save_bicycle_revision(db: Session, bicycle_id: int, base_version: int, document: dict[str, Any], user_id: int | None,
                          message: str = "", restored_from: int | None = None) -> BicycleRevision:
    get_bicycle(db, bicycle_id)
    current = lambda: bicycle_revision(db, bicycle_id)  # noqa: E731
    _advance(db, Bicycle, bicycle_id, base_version, current)
    rev = BicycleRevision(bicycle_id=bicycle_id, version=base_version + 1, document=document, message=message,
                          restored_from=restored_from, created_by=user_id)
    db.add(rev)
    db.execute(update(Bicycle).where(Bicycle.id == bicycle_id).values(name=document.get("name") or "unnamed bicycle"))
    try:
        db.commit()
    except IntegrityError:
        db.rollback()
        raise VersionConflict(current(), base_version) from None
    return rev


def document_diff(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """What changed from parameter-set document ``a`` to ``b``: per key ``{"from", "to"}``."""
    out: dict[str, Any] = {}
    for section in ("parameters", "uncertainty"):
        pa, pb = a.get(section) or {}, b.get(section) or {}
        changed = {k: {"from": pa.get(k), "to": pb.get(k)} for k in sorted(set(pa) | set(pb)) if pa.get(k) != pb.get(k)}
        out[section] = changed
    for key in ("name", "notes"):
        if a.get(key, "") != b.get(key, ""):
            out[key] = {"from": a.get(key, ""), "to": b.get(key, "")}
    return out


def get_design(db: Session, design_id: int) -> Design:
    design = db.get(Design, design_id)
    if design is None:
        raise NotFound(f"no design {design_id}", "design_id")
    return design


def design_revision(db: Session, design_id: int, version: int | None = None) -> DesignRevision:
    design = get_design(db, design_id)
    return _revision(db, DesignRevision, DesignRevision.design_id, design_id, design.head_version, version, "design")


def design_revision_id(db: Session, design_id: int, version: int | None = None) -> tuple[int, int]:
    """(id, version) of a design's revision (immutable, and tied to one immutable plant revision)."""
    return _revision_id(db, Design, DesignRevision, DesignRevision.design_id, design_id, version, "design", "design_id")


def design_revisions(db: Session, design_id: int) -> list[DesignRevision]:
    get_design(db, design_id)
    return list(db.scalars(select(DesignRevision).where(DesignRevision.design_id == design_id).order_by(DesignRevision.version)))


def add_design(db: Session, name: str, bicycle_id: int, fields: dict[str, Any], user_id: int | None) -> DesignRevision:
    design = Design(name=name, bicycle_id=bicycle_id, head_version=1, created_by=user_id)
    db.add(design)
    db.flush()
    rev = DesignRevision(design_id=design.id, version=1, created_by=user_id, **fields)
    db.add(rev)
    db.commit()
    return rev


def save_design_revision(db: Session, design_id: int, base_version: int, fields: dict[str, Any], user_id: int | None,
                         name: str | None = None) -> DesignRevision:
    get_design(db, design_id)
    current = lambda: design_revision(db, design_id)  # noqa: E731
    _advance(db, Design, design_id, base_version, current)
    rev = DesignRevision(design_id=design_id, version=base_version + 1, created_by=user_id, **fields)
    db.add(rev)
    if name:
        db.execute(update(Design).where(Design.id == design_id).values(name=name))
    try:
        db.commit()
    except IntegrityError:
        db.rollback()
        raise VersionConflict(current(), base_version) from None
    return rev
