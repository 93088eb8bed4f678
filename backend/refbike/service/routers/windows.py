"""Analysis windows a person adjusted, kept per trial: immutable rows, the newest one wins.

``PUT /trials/{id}/windows`` adds a row (who, when, the windows, the detected originals);
``windows: null`` goes back to the detected windows without losing the earlier adjustments.
The analysis job and the plots' series route use the newest stored windows when present
(:func:`stored_windows`, :func:`build_windows`).
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from fastapi import APIRouter
from pydantic import BaseModel, Field
from sqlalchemy import select

from refbike.service.deps import Reader, SessionDep, TrialsUser
from refbike.service.problems import Problem
from refbike.service.schemas import IdPath, Strict
from refbike.store.models import Trial, TrialWindows, User

router = APIRouter(tags=["trials"])

MAX_WINDOWS = 200


def stored_windows(db: Any, trial_id: int) -> TrialWindows | None:
    """The newest stored adjustment of a trial (``None``: never adjusted)."""
    return db.scalar(select(TrialWindows).where(TrialWindows.trial_id == trial_id).order_by(TrialWindows.id.desc()).limit(1))


def stored_pairs(db: Any, trial_id: int) -> list[tuple[int, int]] | None:
    """The newest stored windows as ``[(start, stop), ...]``; ``None`` when automatic."""
    row = stored_windows(db, trial_id)
    if row is None or row.windows is None:
        return None
    return [(int(a), int(b)) for a, b in row.windows]


def build_windows(rec: Any, pairs: list[tuple[int, int]]) -> list[Any]:
    """Windows for ``pairs``: a detected window left where it was stays ``auto``; a moved one becomes
    ``manual`` with its original kept (``override_window``); one beyond the detected ones is drawn by hand."""
    from refbike.trials.segmentation import segment_recording
    from refbike.trials.windows import Window, override_window

    auto = list(segment_recording(rec))
    kind = rec.metadata.kind
    return [(auto[i] if (auto[i].start, auto[i].stop) == (a, b) else override_window(auto[i], a, b)) if i < len(auto)
            else Window(a, b, kind, source="manual", note="drawn by hand") for i, (a, b) in enumerate(pairs)]


class WindowsIn(Strict):
    windows: list[tuple[int, int]] | None = Field(
        max_length=MAX_WINDOWS, description="[[start, stop], ...] rows (start inclusive, stop exclusive); null: back to the detected windows")
    comment: str = Field(default="", max_length=2000)


class StoredWindowsOut(BaseModel):
    id: int
    trial_id: int
    windows: list[list[int]] | None
    originals: list[dict[str, Any]]
    comment: str
    created_at: datetime
    created_by: int | None
    created_by_name: str | None


class TrialWindowsOut(BaseModel):
    trial_id: int
    current: StoredWindowsOut | None = Field(description="the newest adjustment (null: never adjusted)")
    history: list[StoredWindowsOut] = Field(description="every adjustment, oldest first")


def windows_out(db: Any, row: TrialWindows) -> dict[str, Any]:
    user = db.get(User, row.created_by) if row.created_by else None
    return {"id": row.id, "trial_id": row.trial_id, "windows": row.windows, "originals": row.originals, "comment": row.comment,
            "created_at": row.created_at, "created_by": row.created_by, "created_by_name": user.username if user else None}


def _trial(db: Any, trial_id: int) -> Trial:
    row = db.get(Trial, trial_id)
    if row is None:
        raise Problem(404, "Not found", f"no trial {trial_id}", "trial_id")
    return row


def _listing(db: Any, trial_id: int) -> dict[str, Any]:
    rows = list(db.scalars(select(TrialWindows).where(TrialWindows.trial_id == trial_id).order_by(TrialWindows.id)))
    history = [windows_out(db, r) for r in rows]
    return {"trial_id": trial_id, "current": history[-1] if history else None, "history": history}


@router.get("/trials/{trial_id}/windows", response_model=TrialWindowsOut,
            summary="The analysis windows a person set for a trial: the newest and every earlier adjustment")
def get_windows(trial_id: IdPath, _: Reader, db: SessionDep) -> dict:
    _trial(db, trial_id)
    return _listing(db, trial_id)


@router.put("/trials/{trial_id}/windows", response_model=TrialWindowsOut,
            summary="Keep adjusted analysis windows for a trial (a new row; earlier ones are kept); null windows: back to detected")
def put_windows(trial_id: IdPath, body: WindowsIn, user: TrialsUser, db: SessionDep) -> dict:
    from refbike.service.routers.plots import _analysis, _recording
    from refbike.trials.segmentation import segment_recording

    trial = _trial(db, trial_id)
    if trial.kind not in ("impulse", "sine"):
        raise Problem(422, "Trial not analysable", f"{trial.filename}: trial kind unknown; windows need a kind", "trial_id")
    try:
        rec = _recording(trial)
    except Exception as exc:  # a stored recording that no longer reads
        raise Problem(422, "Trial not analysable", f"{trial.filename}: {exc}", "trial_id") from None
    pairs = None
    if body.windows is not None:
        if not body.windows:
            raise Problem(422, "Invalid windows", "give at least one window, or null for the detected windows", "windows")
        pairs = []
        for i, (a, b) in enumerate(body.windows):
            if not 0 <= a < b <= rec.n_rows:
                raise Problem(422, "Invalid windows", f"window {i + 1} ({a}:{b}) must satisfy 0 <= start < stop <= {rec.n_rows}",
                              f"windows.{i}")
            pairs.append((int(a), int(b)))
        try:  # refuse windows the analysis cannot use, before they are kept (and warm the plots' cache)
            _analysis(trial, rec, pairs, "default")
        except ValueError as exc:
            raise Problem(422, "Invalid windows", f"{trial.filename}: {exc}", "windows") from None
    originals = [w.as_dict() for w in segment_recording(rec)]
    db.add(TrialWindows(trial_id=trial_id, windows=[list(p) for p in pairs] if pairs is not None else None,
                        originals=originals, comment=body.comment, created_by=user.id))
    db.commit()
    return _listing(db, trial_id)
