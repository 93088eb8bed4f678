"""Field types shared by the request schemas and the job parameters (pydantic, no HTTP types)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

from refbike.dynamics.controllers import THESIS_SIL

__all__ = ["MAX_ID", "Id", "Strict", "SolveAtIn", "SilIn", "Speed", "Frequency"]

#: ids and versions are 32-bit integer columns (PostgreSQL ``integer``)
MAX_ID = 2**31 - 1
Id = Annotated[int, Field(ge=1, le=MAX_ID)]
#: a speed on a grid, m/s
Speed = Annotated[float, Field(ge=-100, le=100)]
#: a frequency, Hz
Frequency = Annotated[float, Field(gt=0, le=100)]


class Strict(BaseModel):
    """Unknown keys are refused, naming the key; numbers must be JSON numbers ("85" is not 85,
    true is not 1) and finite (NaN and Infinity, which Python's JSON reader accepts, are refused)."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


SolveAtIn = Annotated[float, Field(ge=0, le=100)] | Literal["each_speed", "all_speeds"]


class SilIn(Strict):
    v_avg: float = Field(default=THESIS_SIL.v_avg, gt=0, le=30, description="m/s")
    k_low: float = Field(default=THESIS_SIL.k_low, ge=0, le=1000)
    k_high: float = Field(default=THESIS_SIL.k_high, ge=0, le=1000)
