"""``POST /plots/design-preview``: a reference design solved without storing it (the design card's preview)."""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import Field

from refbike.dynamics.controllers import SilController
from refbike.dynamics.parameters import parameter_set_from_dict
from refbike.service.deps import Reader, SessionDep
from refbike.service.design_preview import design_preview as preview
from refbike.service.loop_eigen import NO_SIL
from refbike.service.schemas import MAX_ID, SilIn, SolveAtIn, Strict
from refbike.service.speed_grid import parse_grid
from refbike.store import repositories as repo

router = APIRouter(prefix="/plots", tags=["plots"])


class DesignPreviewIn(Strict):
    bicycle_id: int = Field(ge=1, le=MAX_ID)
    plant_version: int | None = Field(default=None, ge=1, le=MAX_ID)
    changes: dict[str, float]
    dependent: list[str] = Field(max_length=26)
    solve_at: SolveAtIn
    speeds: str = Field(default="0.5:8:76", max_length=2000, description="START:STOP:N or a list, m/s")
    sil: SilIn | None = Field(default=None, description="add the steer-into-lean controller to every loop; none: no SIL")
    suggest: bool = Field(default=True, description="also rank dependent sets that match at all speeds")


@router.post("/design-preview", summary="Solve a reference without storing it: values, residual per speed, feasibility, "
                                        "suggested dependent sets, eigenvalues of plant, reference and loops")
def design_preview(body: DesignPreviewIn, _: Reader, db: SessionDep) -> dict:
    plant = parameter_set_from_dict(repo.bicycle_revision(db, body.bicycle_id, body.plant_version).document)
    sil = SilController(body.sil.v_avg, body.sil.k_low, body.sil.k_high) if body.sil else NO_SIL
    return preview(plant, dict(body.changes), list(body.dependent), body.solve_at, parse_grid(body.speeds), sil, body.suggest)
