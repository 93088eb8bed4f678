"""A trial as the review pages draw it: time series, windows, fits and fitted curves; identified markers.

The curves are the fits themselves: the weave model over each impulse window, and for a sine
window the least-squares sine (with offset and drift) at the trial's frequency.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from refbike.service.encoding import plain
from refbike.service.errors import Invalid
from refbike.service.trial_analysis import MAX_WINDOWS, cached_analysis, cached_recording, stored_windows, windows_out
from refbike.service.trial_gain_table import trial_gain_tables
from refbike.service.trial_store import get_trial
from refbike.store.models import StoredTrial
from refbike.trials.recording import Recording
from refbike.trials.weave_fit import weave_model

__all__ = ["SERIES", "parse_window_text", "fitted_curves", "trial_series", "review_markers"]

#: series a trial view draws (when the recording has them)
SERIES = ("lean_rate", "lean_angle", "hand_torque", "fork_angle", "fork_rate", "y_acceleration", "speed")


def parse_window_text(text: str | None, n_rows: int) -> list[tuple[int, int]] | None:
    """``START:STOP,...`` (rows) -> pairs, at most :data:`MAX_WINDOWS`; ``None`` for no text."""
    if text is None or not text.strip():
        return None
    out = []
    for part in text.split(","):
        try:
            a, b = (int(x) for x in part.split(":"))
        except ValueError:
            raise Invalid(f"each window is START:STOP (rows), got {part!r}", "windows", "Invalid windows") from None
        if not 0 <= a < b <= n_rows:
            raise Invalid(f"window {a}:{b} must satisfy 0 <= start < stop <= {n_rows}", "windows", "Invalid windows")
        out.append((a, b))
    return out[:MAX_WINDOWS]


def fitted_curves(rec: Recording, kind: str, entries: Sequence[dict[str, Any]], frequency_hz: float | None) -> list[dict[str, Any]]:
    """The fitted curve over each analysed window (time in s)."""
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


def _refused(trial: StoredTrial, exc: Exception) -> Invalid:
    return Invalid(f"{trial.filename}: {exc}", "trial_id", "StoredTrial not analysable")


def trial_series(db: Session, trial_id: int, windows: str | None, method: str) -> dict[str, Any]:
    """The series document: windows from the query, else the stored ones a person kept, else detected."""
    trial = get_trial(db, trial_id)
    rec = cached_recording(trial)
    chosen = parse_window_text(windows, rec.n_rows)
    stored = stored_windows(db, trial_id)
    if chosen is None and stored is not None and stored.windows is not None:  # the windows a person kept win
        chosen = [(int(a), int(b)) for a, b in stored.windows if 0 <= int(a) < int(b) <= rec.n_rows] or None
    try:
        result = cached_analysis(trial, rec, chosen, method)
    except ValueError as exc:
        raise _refused(trial, exc) from None
    doc = result.as_dict()
    entries = doc.get("weave") or doc.get("bode") or []
    return {"trial_id": trial_id, "filename": trial.filename, "kind": trial.kind, "controller": trial.controller,
            "speed_mps": trial.speed_mps, "frequency_hz": trial.frequency_hz, "sample_rate_hz": rec.sample_rate_hz,
            "t": rec.time().tolist(), "series": {n: rec[n].tolist() for n in SERIES if n in rec},
            "windows": [w.as_dict() for w in result.windows], "analysis": plain(doc),
            "fitted": fitted_curves(rec, trial.kind, entries, trial.frequency_hz),
            "stored_windows": plain(windows_out(db, stored)) if stored is not None else None,
            "windows_from": "query" if windows else ("stored" if stored is not None and stored.windows is not None else "detected")}


def review_markers(db: Session, trial_ids: Sequence[int] | None, method: str) -> dict[str, Any]:
    """Identified weave eigenvalues and Bode gains of trials (every trial when ``trial_ids`` is None)."""
    rows = ([get_trial(db, i) for i in trial_ids] if trial_ids
            else list(db.scalars(select(StoredTrial).where(StoredTrial.archived_at.is_(None)).order_by(StoredTrial.id))))
    weave, bode, skipped = [], [], []
    tables = trial_gain_tables(db, rows)
    for trial in rows:
        if trial.kind not in ("impulse", "sine"):
            skipped.append({"trial_id": trial.id, "filename": trial.filename, "reason": "trial kind unknown"})
            continue
        try:
            doc = cached_analysis(trial, cached_recording(trial), None, method).as_dict()
        except ValueError as exc:
            skipped.append({"trial_id": trial.id, "filename": trial.filename, "reason": str(exc)})
            continue
        # recorded from the simulated bike (the recording job notes it): the pages mark these apart from real trials
        simulated = ((trial.meta or {}).get("recording") or {}).get("simulated") is True
        # the table on the bike (recorded or tagged): the page sets plain and compensated tables side by side
        table = tables[trial.id]
        base = {"trial_id": trial.id, "filename": trial.filename, "controller": trial.controller, "speed_mps": trial.speed_mps,
                "simulated": simulated, "gain_table_id": table["gain_table_id"], "compensated": table["compensated"],
                "gain_table_source": table["source"]}
        for e in doc.get("weave", []):
            weave.append({**base, "sigma": e["sigma"], "omega": e["omega"], "window": e["window"], "accepted": e.get("accepted", True)})
        for e in doc.get("bode", []):
            bode.append({**base, "frequency_hz": e["frequency_hz"], "lean_rate_db": e["lean_rate_db"],
                         "fork_angle_db": e["fork_angle_db"], "window": e["window"]})
    return plain({"method": method, "weave": weave, "bode": bode, "skipped": skipped,
                  "digest": hashlib.sha256(",".join(t.sha256 for t in rows).encode()).hexdigest()[:16]})
