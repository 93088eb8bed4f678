"""``GET /plots/designs/{id}/theory`` and ``.../gains``: what a stored design predicts, for the design pages."""

from __future__ import annotations

from fastapi import APIRouter, Query

from refbike.dynamics.controllers import THESIS_SIL, SilController
from refbike.service.deps import Reader, SessionDep
from refbike.service.design_loading import load_design
from refbike.service.design_theory import tabulated_gains, theory
from refbike.service.errors import Invalid
from refbike.service.schemas import MAX_ID, IdPath
from refbike.service.speed_grid import parse_grid

router = APIRouter(prefix="/plots", tags=["plots"])


@router.get("/designs/{design_id}/theory", summary="Theory for matching off and on: eigenvalues over speed and Bode gains at one speed")
def design_theory(design_id: IdPath, _: Reader, db: SessionDep,
                  speeds: str = Query("1:6:51", max_length=2000), bode_speed: float = Query(4.0, gt=0, le=30),
                  frequencies: str = Query("0.5:4:141", max_length=2000), version: int | None = Query(None, ge=1, le=MAX_ID),
                  v_avg: float = Query(THESIS_SIL.v_avg, gt=0, le=30), k_low: float = Query(THESIS_SIL.k_low, ge=0, le=1000),
                  k_high: float = Query(THESIS_SIL.k_high, ge=0, le=1000)) -> dict:
    design = load_design(db, design_id, version)
    grid, f = parse_grid(speeds), parse_grid(frequencies, positive=True, field="frequencies")
    return theory(design, SilController(v_avg=v_avg, k_low=k_low, k_high=k_high), grid, bode_speed, f)


@router.get("/designs/{design_id}/gains",
            summary="Model-matching + SIL gains tabulated for the bike (to review, then store as a gain table)")
def design_gains(design_id: IdPath, _: Reader, db: SessionDep,
                 v_min: float = Query(1.0, gt=0, le=30), v_max: float = Query(8.0, gt=0, le=30),
                 tolerance: float = Query(0.01, gt=0, le=0.5), version: int | None = Query(None, ge=1, le=MAX_ID),
                 v_avg: float = Query(THESIS_SIL.v_avg, gt=0, le=30), k_low: float = Query(THESIS_SIL.k_low, ge=0, le=1000),
                 k_high: float = Query(THESIS_SIL.k_high, ge=0, le=1000)) -> dict:
    if v_max <= v_min:  # refused before the design is solved
        raise Invalid(f"v_max ({v_max}) must exceed v_min ({v_min})", "v_max")
    sil = SilController(v_avg=v_avg, k_low=k_low, k_high=k_high)
    return tabulated_gains(load_design(db, design_id, version), sil, v_min, v_max, tolerance)
