"""The numbers behind the browser UI's plots: design previews, theory curves, trial time series.

Everything here is computed from stored rows and returned as plain arrays; nothing is stored
(the pages save through the resource routers). Compute stays in Python, the pages only draw.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from threading import Lock
from typing import Any

import numpy as np
from fastapi import APIRouter, Query
from pydantic import Field

from refbike.dynamics.closed_loop import frequency_response, off_loop, on_loop, reference_loop
from refbike.dynamics.controllers import THESIS_SIL, ModelMatching, SilController
from refbike.dynamics.errors import MatchingInfeasible, ParameterError
from refbike.dynamics.feasibility import check_feasibility
from refbike.dynamics.matching import RESIDUAL_SPEEDS, SPEED_CONDITIONS, SolvedReference, solve_reference, suggest_dependent_sets
from refbike.dynamics.modes import eigen_sweep
from refbike.dynamics.parameters import ParameterSet, parameter_set_from_dict
from refbike.service.compute import parse_speeds
from refbike.service.deps import Reader, SessionDep
from refbike.service.problems import Problem
from refbike.service.schemas import MAX_ID, IdPath, SilIn, SolveAtIn, Strict
from refbike.store import repositories as repo
from refbike.store.models import DesignRevision, Trial

router = APIRouter(prefix="/plots", tags=["plots"])

#: series a trial view draws (when the recording has them)
SERIES = ("lean_rate", "lean_angle", "hand_torque", "fork_angle", "fork_rate", "y_acceleration", "speed")


def _sil(v_avg: float, k_low: float, k_high: float) -> SilController:
    return SilController(v_avg=v_avg, k_low=k_low, k_high=k_high)


def _pairs(z: np.ndarray) -> list[list[float | None]]:
    return [[None, None] if not np.isfinite(x) else [float(x.real), float(x.imag)] for x in z]


def _eigen(system: Any, speeds: np.ndarray) -> dict[str, Any]:
    """Tracked eigenvalues as real and imaginary parts per speed, plus the labelled weave."""
    sweep = eigen_sweep(system, speeds, critical_speeds=False)
    eig = np.asarray(sweep.eigenvalues)
    return {"real": eig.real.tolist(), "imag": eig.imag.tolist(), "weave": _pairs(np.asarray(sweep.modes["weave"]))}


def _feasibility(values: dict[str, Any], speeds: np.ndarray | None = None) -> dict[str, Any]:
    """The feasibility report; for a reference varying with speed, checked at each of ``speeds``."""
    if speeds is None:
        rep = check_feasibility({k: float(v) for k, v in values.items()})
        return {"feasible": rep.feasible, "checked": rep.checked, "skipped": rep.skipped,
                "violations": [{"constraint": v.constraint, "margin": v.margin, "message": v.message} for v in rep.violations]}
    out: dict[str, Any] = {"feasible": True, "checked": [], "skipped": [], "violations": []}
    for i, v in enumerate(speeds):
        rep = check_feasibility({k: float(np.asarray(x).reshape(-1)[i] if np.ndim(x) else x) for k, x in values.items()})
        out["checked"], out["skipped"] = rep.checked, rep.skipped
        out["feasible"] = out["feasible"] and rep.feasible
        out["violations"] += [{"constraint": x.constraint, "margin": x.margin, "message": f"at {v:g} m/s: {x.message}"}
                              for x in rep.violations]
    out["violations"] = out["violations"][:60]
    return out


def _loops(plant: ParameterSet, solved: SolvedReference | None, sil: SilController, speeds: np.ndarray) -> dict[str, Any]:
    """Plant, reference, plant + SIL (matching off) and plant + matching + SIL (matching on)."""
    traces: dict[str, Any] = {"plant": _eigen(plant, speeds)}
    if sil.k_low or sil.k_high:
        traces["off"] = _eigen(off_loop(plant, sil), speeds)
    if solved is not None:
        traces["reference"] = _eigen(reference_loop(solved, SilController(0.0, 0.0, 0.0)), speeds)
        if sil.k_low or sil.k_high:
            traces["reference_sil"] = _eigen(reference_loop(solved, sil), speeds)
        traces["on"] = _eigen(on_loop(plant, solved, sil), speeds)
    return traces


class DesignPreviewIn(Strict):
    bicycle_id: int = Field(ge=1, le=MAX_ID)
    plant_version: int | None = Field(default=None, ge=1, le=MAX_ID)
    changes: dict[str, float]
    dependent: list[str] = Field(max_length=26)
    solve_at: SolveAtIn
    speeds: str = Field(default="0.5:8:76", max_length=2000, description="START:STOP:N or a list, m/s")
    sil: SilIn | None = Field(default=None, description="add the steer-into-lean controller to every loop; none: no SIL")
    suggest: bool = Field(default=True, description="also rank dependent sets that match at all speeds")


def _preview(plant: ParameterSet, changes: dict[str, float], dependent: list[str], solve_at: Any, speeds: np.ndarray,
             sil: SilController, suggest: bool) -> dict[str, Any]:
    out: dict[str, Any] = {"plant": {"name": plant.name, "values": dict(plant.values)}, "changes": changes,
                           "dependent": dependent, "solve_at": solve_at, "speeds": speeds.tolist()}
    try:
        solved = solve_reference(plant, changes, dependent, solve_at)
    except MatchingInfeasible as exc:
        out.update(status="infeasible", message=str(exc), failing=list(exc.failing), suggestions=list(exc.suggestions or []),
                   reference=None, residual=None, feasibility=None, eigen=_loops(plant, None, sil, speeds))
        return out
    resid = np.abs(np.asarray(solved.residual_per_speed, dtype=float))
    out.update(status="solved", message="", failing=[], residual=float(solved.residual),
               residual_per_speed={"speeds": RESIDUAL_SPEEDS.tolist(), "conditions": list(SPEED_CONDITIONS),
                                   "values": resid.tolist(), "max": resid.max(axis=1).tolist() if resid.size else []})
    if solved.varies_with_speed:
        grid = np.asarray(solved.speeds)
        out["reference"] = {"varies_with_speed": True, "values": {**plant.values, **solved.changed},
                            "per_speed": {"speeds": grid.tolist(), **{k: v.tolist() for k, v in solved.per_speed.items()}}}
        check = grid[:: max(1, grid.size // 16)]
        out["feasibility"] = _feasibility(solved.reference_values(check), check)
    else:
        values = dict(solved.reference().values)
        out["reference"] = {"varies_with_speed": False, "values": values, "dependent_values": dict(solved.values)}
        out["feasibility"] = _feasibility(values)
    out["suggestions"] = suggest_dependent_sets(plant, changes, dependent) if suggest else []
    out["eigen"] = _loops(plant, solved, sil, speeds)
    return out


@router.post("/design-preview", summary="Solve a reference without storing it: values, residual per speed, feasibility, suggested dependent sets, eigenvalues of plant, reference and loops")
def design_preview(body: DesignPreviewIn, _: Reader, db: SessionDep) -> dict:
    plant = parameter_set_from_dict(repo.bicycle_revision(db, body.bicycle_id, body.plant_version).document)
    sil = _sil(body.sil.v_avg, body.sil.k_low, body.sil.k_high) if body.sil else SilController(0.0, 0.0, 0.0)
    return _preview(plant, dict(body.changes), list(body.dependent), body.solve_at, parse_speeds(body.speeds), sil, body.suggest)


def _design(db: Any, design_id: int, version: int | None) -> tuple[DesignRevision, ParameterSet, SolvedReference]:
    rev = repo.design_revision(db, design_id, version)
    plant = parameter_set_from_dict(rev.plant_revision.document)
    try:
        solved = solve_reference(plant, dict(rev.changes), list(rev.dependent), rev.solve_at)
    except MatchingInfeasible as exc:
        raise Problem(422, "Design not matchable", f"design {design_id} has no solved reference: {exc}", "design_id") from None
    return rev, plant, solved


def _freqs(text: str) -> np.ndarray:
    f = parse_speeds(text)  # same grammar; the range check (|x| <= 100) suits Hz too
    if np.any(f <= 0):
        raise ParameterError("frequencies", "frequencies must be positive (Hz)")
    return f


@router.get("/designs/{design_id}/theory", summary="Theory for matching off and on: eigenvalues over speed and Bode gains at one speed")
def design_theory(design_id: IdPath, _: Reader, db: SessionDep,
                  speeds: str = Query("1:6:51", max_length=2000), bode_speed: float = Query(4.0, gt=0, le=30),
                  frequencies: str = Query("0.5:4:141", max_length=2000), version: int | None = Query(None, ge=1, le=MAX_ID),
                  v_avg: float = Query(THESIS_SIL.v_avg, gt=0, le=30), k_low: float = Query(THESIS_SIL.k_low, ge=0, le=1000),
                  k_high: float = Query(THESIS_SIL.k_high, ge=0, le=1000)) -> dict:
    rev, plant, solved = _design(db, design_id, version)
    sil = _sil(v_avg, k_low, k_high)
    grid, f = parse_speeds(speeds), _freqs(frequencies)
    loops = {"off": off_loop(plant, sil), "on": on_loop(plant, solved, sil), "reference_sil": reference_loop(solved, sil)}
    bode = {}
    for name, loop in loops.items():
        fr = frequency_response(loop, bode_speed, f)
        bode[name] = {"lean_rate_db": fr.gain_db["lean_rate"].tolist(), "fork_angle_db": fr.gain_db["fork_angle"].tolist(),
                      "lean_rate_phase_deg": fr.phase_deg["lean_rate"].tolist(), "fork_angle_phase_deg": fr.phase_deg["fork_angle"].tolist()}
    return {"design_id": design_id, "version": rev.version, "sil": {"v_avg": v_avg, "k_low": k_low, "k_high": k_high},
            "eigen": {"speeds": grid.tolist(), **{n: _eigen(loop, grid) for n, loop in loops.items()}},
            "bode": {"speed": bode_speed, "frequencies_hz": f.tolist(), **bode}}


@router.get("/designs/{design_id}/gains", summary="Model-matching + SIL gains tabulated for the bike (to review, then store as a gain table)")
def design_gains(design_id: IdPath, _: Reader, db: SessionDep, v_min: float = Query(1.0, gt=0, le=30), v_max: float = Query(8.0, gt=0, le=30),
                 tolerance: float = Query(0.01, gt=0, le=0.5), version: int | None = Query(None, ge=1, le=MAX_ID),
                 v_avg: float = Query(THESIS_SIL.v_avg, gt=0, le=30), k_low: float = Query(THESIS_SIL.k_low, ge=0, le=1000),
                 k_high: float = Query(THESIS_SIL.k_high, ge=0, le=1000)) -> dict:
    from refbike.dynamics.gain_table import build_gain_table

    if v_max <= v_min:
        raise Problem(422, "Invalid request", f"v_max ({v_max}) must exceed v_min ({v_min})", "v_max")
    rev, plant, solved = _design(db, design_id, version)
    try:
        table = build_gain_table(plant, ModelMatching(plant, solved, _sil(v_avg, k_low, k_high)), v_min, v_max, tolerance)
    except ValueError as exc:
        raise Problem(422, "Gain table refused", str(exc), "tolerance") from None
    doc = table.to_dict()
    bound = doc.get("weave_error_bound")
    doc["weave_error_bound"] = float(bound) if bound is not None and np.isfinite(bound) else None
    return {"design_id": design_id, "design_version": rev.version, **doc}


# --- trials ----------------------------------------------------------------------------------
_CACHE: OrderedDict[tuple, Any] = OrderedDict()
_CACHE_LOCK = Lock()
_CACHE_SIZE = 64


def _cached(key: tuple, make: Any) -> Any:
    with _CACHE_LOCK:
        if key in _CACHE:
            _CACHE.move_to_end(key)
            return _CACHE[key]
    value = make()
    with _CACHE_LOCK:
        _CACHE[key] = value
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    return value


def _recording(trial: Trial) -> Any:
    from refbike.service.job_kinds import _recording as read

    return _cached(("rec", trial.sha256, trial.kind, trial.controller, trial.speed_mps, trial.frequency_hz), lambda: read(trial))


def _parse_windows(text: str | None, n_rows: int) -> list[tuple[int, int]] | None:
    if text is None or not text.strip():
        return None
    out = []
    for part in text.split(","):
        try:
            a, b = (int(x) for x in part.split(":"))
        except ValueError:
            raise Problem(422, "Invalid windows", f"each window is START:STOP (rows), got {part!r}", "windows") from None
        if not 0 <= a < b <= n_rows:
            raise Problem(422, "Invalid windows", f"window {a}:{b} must satisfy 0 <= start < stop <= {n_rows}", "windows")
        out.append((a, b))
    return out[:200]


def _analysis(trial: Trial, rec: Any, windows: list[tuple[int, int]] | None, method: str) -> Any:
    from refbike.trials.analysis import analyse_recording

    def make() -> Any:
        from refbike.service.routers.windows import build_windows

        wins = build_windows(rec, windows) if windows is not None else None
        return analyse_recording(rec, wins, method=method, file=trial.filename)

    key = ("analysis", trial.sha256, trial.kind, trial.controller, trial.speed_mps, trial.frequency_hz, tuple(windows or ()), method)
    return _cached(key, make)


def _fitted(rec: Any, kind: str, entries: list[dict[str, Any]], frequency_hz: float | None) -> list[dict[str, Any]]:
    from refbike.trials.weave_fit import weave_model

    t_all = rec.time()
    curves = []
    for e in entries:
        a, b = e["window"]
        t = t_all[a:b]
        if kind == "impulse":
            c = e.get("c") or [0.0, 0.0, 0.0]
            y = weave_model(np.arange(b - a) / rec.sample_rate_hz, e["sigma"], e["omega"], *c)
            curves.append({"window": [a, b], "signal": "lean_rate", "t": t.tolist(), "y": np.asarray(y).tolist()})
        else:
            f = e.get("frequency_hz") or frequency_hz
            X = np.column_stack([np.ones_like(t), t - t[0], np.cos(2 * np.pi * f * t), np.sin(2 * np.pi * f * t)])
            for signal in ("hand_torque", "lean_rate", "fork_angle"):
                coef, *_ = np.linalg.lstsq(X, rec[signal][a:b], rcond=None)
                curves.append({"window": [a, b], "signal": signal, "t": t.tolist(), "y": (X @ coef).tolist()})
    return curves


def _trial(db: Any, trial_id: int) -> Trial:
    row = db.get(Trial, trial_id)
    if row is None:
        raise Problem(404, "Not found", f"no trial {trial_id}", "trial_id")
    return row


def _refusal(trial: Trial, exc: Exception) -> Problem:
    return Problem(422, "Trial not analysable", f"{trial.filename}: {exc}", "trial_id")


@router.get("/trials/{trial_id}/series", summary="A trial's time series with its analysis windows, fits and fitted curves")
def trial_series(trial_id: IdPath, _: Reader, db: SessionDep,
                 windows: str | None = Query(None, max_length=4000, description="START:STOP,... rows: adjusted windows (else automatic)"),
                 method: str = Query("default", pattern="^(default|thesis)$")) -> dict:
    trial = _trial(db, trial_id)
    rec = _recording(trial)
    chosen = _parse_windows(windows, rec.n_rows)
    from refbike.service.routers.windows import stored_windows, windows_out

    stored = stored_windows(db, trial_id)
    if chosen is None and stored is not None and stored.windows is not None:  # the windows a person kept win
        chosen = [(int(a), int(b)) for a, b in stored.windows if 0 <= int(a) < int(b) <= rec.n_rows] or None
    try:
        result = _analysis(trial, rec, chosen, method)
    except ValueError as exc:
        raise _refusal(trial, exc) from None
    doc = result.as_dict()
    entries = doc.get("weave") or doc.get("bode") or []
    t = rec.time()
    return {"trial_id": trial_id, "filename": trial.filename, "kind": trial.kind, "controller": trial.controller,
            "speed_mps": trial.speed_mps, "frequency_hz": trial.frequency_hz, "sample_rate_hz": rec.sample_rate_hz,
            "t": t.tolist(), "series": {n: rec[n].tolist() for n in SERIES if n in rec},
            "windows": [w.as_dict() for w in result.windows], "analysis": _plain(doc),
            "fitted": _fitted(rec, trial.kind, entries, trial.frequency_hz),
            "stored_windows": _plain(windows_out(db, stored)) if stored is not None else None,
            "windows_from": "query" if windows else ("stored" if stored is not None and stored.windows is not None else "detected")}


def _plain(value: Any) -> Any:
    from refbike.service.job_kinds import plain

    return plain(value)


@router.get("/review", summary="Identified values of trials (weave eigenvalues, Bode gains) as markers for the theory plots")
def review_markers(_: Reader, db: SessionDep, trial_ids: str | None = Query(None, max_length=20000, description="comma-separated; default every trial"),
                   method: str = Query("default", pattern="^(default|thesis)$")) -> dict:
    from sqlalchemy import select

    if trial_ids:
        try:
            ids = [int(x) for x in trial_ids.split(",") if x.strip()]
        except ValueError:
            raise Problem(422, "Invalid request", "trial_ids must be comma-separated integers", "trial_ids") from None
        rows = [_trial(db, i) for i in ids]
    else:
        rows = list(db.scalars(select(Trial).order_by(Trial.id)))
    weave, bode, skipped = [], [], []
    for trial in rows:
        if trial.kind not in ("impulse", "sine"):
            skipped.append({"trial_id": trial.id, "filename": trial.filename, "reason": "trial kind unknown"})
            continue
        try:
            doc = _analysis(trial, _recording(trial), None, method).as_dict()
        except ValueError as exc:
            skipped.append({"trial_id": trial.id, "filename": trial.filename, "reason": str(exc)})
            continue
        base = {"trial_id": trial.id, "filename": trial.filename, "controller": trial.controller, "speed_mps": trial.speed_mps}
        for e in doc.get("weave", []):
            weave.append({**base, "sigma": e["sigma"], "omega": e["omega"], "window": e["window"], "accepted": e.get("accepted", True)})
        for e in doc.get("bode", []):
            bode.append({**base, "frequency_hz": e["frequency_hz"], "lean_rate_db": e["lean_rate_db"],
                         "fork_angle_db": e["fork_angle_db"], "window": e["window"]})
    return _plain({"method": method, "weave": weave, "bode": bode, "skipped": skipped,
                   "digest": hashlib.sha256(",".join(t.sha256 for t in rows).encode()).hexdigest()[:16]})
