"""Analysis windows a person adjusted, kept per trial: immutable rows, the newest one wins.

``PUT /trials/{id}/windows`` adds a row (who, when, the windows, the detected originals);
``windows: null`` goes back to the detected windows without losing the earlier adjustments
(:mod:`refbike.service.trial_analysis` keeps them and checks them).
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from fastapi import APIRouter
from pydantic import BaseModel, Field, StrictInt
from pydantic import Strict as StrictMode

from refbike.service.deps import Reader, SessionDep, TrialsUser
from refbike.service.schemas import IdPath, Strict
from refbike.service.trial_analysis import MAX_WINDOWS, save_windows, windows_listing
from refbike.service.trial_store import get_trial

router = APIRouter(tags=["trials"])


class WindowsIn(Strict):
    # JSON has no tuples: the pairs come as lists (StrictMode(False)), their numbers stay strict
    windows: list[Annotated[tuple[StrictInt, StrictInt], StrictMode(False)]] | None = Field(
        max_length=MAX_WINDOWS,
        description="[[start, stop], ...] rows (start inclusive, stop exclusive); null: back to the detected windows")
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


@router.get("/trials/{trial_id}/windows", response_model=TrialWindowsOut,
            summary="The analysis windows a person set for a trial: the newest and every earlier adjustment")
def get_windows(trial_id: IdPath, _: Reader, db: SessionDep) -> dict:
    get_trial(db, trial_id)
    return windows_listing(db, trial_id)


@router.put("/trials/{trial_id}/windows", response_model=TrialWindowsOut,
            summary="Keep adjusted analysis windows for a trial (a new row; earlier ones are kept); null windows: back to detected")
def put_windows(trial_id: IdPath, body: WindowsIn, user: TrialsUser, db: SessionDep) -> dict:
    save_windows(db, get_trial(db, trial_id), body.windows, body.comment, user.id)
    return windows_listing(db, trial_id)
