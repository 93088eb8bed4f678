"""``GET /plots/trials/{id}/series`` and ``GET /plots/review``: trials as the review pages draw them."""

from __future__ import annotations

from fastapi import APIRouter, Query

from refbike.service.deps import Reader, SessionDep
from refbike.service.errors import Invalid
from refbike.service.schemas import IdPath
from refbike.service.trial_review import review_markers as markers
from refbike.service.trial_review import trial_series as series

router = APIRouter(prefix="/plots", tags=["plots"])


@router.get("/trials/{trial_id}/series", summary="A trial's time series with its analysis windows, fits and fitted curves")
def trial_series(trial_id: IdPath, _: Reader, db: SessionDep,
                 windows: str | None = Query(None, max_length=4000, description="START:STOP,... rows: adjusted windows (else automatic)"),
                 method: str = Query("default", pattern="^(default|thesis)$")) -> dict:
    return series(db, trial_id, windows, method)


@router.get("/review", summary="Identified values of trials (weave eigenvalues, Bode gains) as markers for the theory plots")
def review_markers(_: Reader, db: SessionDep,
                   trial_ids: str | None = Query(None, max_length=20000, description="comma-separated; default every trial"),
                   method: str = Query("default", pattern="^(default|thesis)$")) -> dict:
    ids = None
    if trial_ids:
        try:
            ids = [int(x) for x in trial_ids.split(",") if x.strip()]
        except ValueError:
            raise Invalid("trial_ids must be comma-separated integers", "trial_ids") from None
    return markers(db, ids, method)
