"""Stored trials as recordings and analyses: the windows a person kept, the weave fit / Bode gains.

Windows a person adjusted are immutable rows (``TrialWindows``), the newest one wins;
``windows=None`` goes back to the detected windows without losing the earlier adjustments. The
analysis job, the windows routes and the plots all read trials and analyse them through here,
with one bounded cache of parsed recordings and analyses per process (keyed by the trial's sha256
and metadata, so a stored trial's entry never goes stale).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Hashable, Sequence
from threading import Lock
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from refbike.service.errors import Invalid
from refbike.service.trial_store import read_trial
from refbike.store.models import StoredTrial, TrialWindows, User
from refbike.trials.analysis import TrialAnalysis, analyse_recording
from refbike.trials.recording import Recording
from refbike.trials.segmentation import segment_recording
from refbike.trials.windows import Window, override_window

__all__ = ["MAX_WINDOWS", "stored_windows", "stored_pairs", "build_windows", "windows_out", "windows_listing",
           "save_windows", "cached_recording", "cached_analysis", "analysable_recording"]

#: windows one adjustment may hold
MAX_WINDOWS = 200

_CACHE: OrderedDict[Hashable, Any] = OrderedDict()
_CACHE_LOCK = Lock()
_CACHE_SIZE = 64


def _cached(key: Hashable, make: Callable[[], Any]) -> Any:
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


def _trial_key(trial: StoredTrial) -> tuple:
    return (trial.sha256, trial.kind, trial.controller, trial.speed_mps, trial.frequency_hz)


def cached_recording(trial: StoredTrial) -> Recording:
    """The trial read as a recording (cached)."""
    return _cached(("rec", *_trial_key(trial)), lambda: read_trial(trial))


def analysable_recording(trial: StoredTrial) -> Recording:
    """The recording of a trial that windows can be set on; :class:`Invalid` (field ``trial_id``) otherwise."""
    if trial.kind not in ("impulse", "sine"):
        raise Invalid(f"{trial.filename}: trial kind unknown; windows need a kind", "trial_id", "Trial not analysable")
    try:
        return cached_recording(trial)
    except Exception as exc:  # a stored recording that no longer reads
        raise Invalid(f"{trial.filename}: {exc}", "trial_id", "Trial not analysable") from None


def build_windows(rec: Recording, pairs: Sequence[tuple[int, int]]) -> list[Window]:
    """Windows for ``pairs``: a detected window left where it was stays ``auto``; a moved one becomes
    ``manual`` with its original kept (``override_window``); one beyond the detected ones is drawn by hand."""
    auto = list(segment_recording(rec))
    kind = rec.metadata.kind
    return [(auto[i] if (auto[i].start, auto[i].stop) == (a, b) else override_window(auto[i], a, b)) if i < len(auto)
            else Window(a, b, kind, source="manual", note="drawn by hand") for i, (a, b) in enumerate(pairs)]


def cached_analysis(trial: StoredTrial, rec: Recording, pairs: Sequence[tuple[int, int]] | None, method: str) -> TrialAnalysis:
    """Weave fit (impulse trial) or Bode gains (sine trial) over ``pairs`` (``None``: detected windows), cached.

    Raises
    ------
    ValueError
        When the analysis refuses the trial or the windows.
    """
    def make() -> TrialAnalysis:
        wins = build_windows(rec, pairs) if pairs is not None else None
        return analyse_recording(rec, wins, method=method, file=trial.filename)

    return _cached(("analysis", *_trial_key(trial), tuple(pairs or ()), method), make)


def stored_windows(db: Session, trial_id: int) -> TrialWindows | None:
    """The newest stored adjustment of a trial (``None``: never adjusted)."""
    return db.scalar(select(TrialWindows).where(TrialWindows.trial_id == trial_id).order_by(TrialWindows.id.desc()).limit(1))


def stored_pairs(db: Session, trial_id: int) -> list[tuple[int, int]] | None:
    """The newest stored windows as ``[(start, stop), ...]``; ``None`` when automatic."""
    row = stored_windows(db, trial_id)
    if row is None or row.windows is None:
        return None
    return [(int(a), int(b)) for a, b in row.windows]


def windows_out(db: Session, row: TrialWindows) -> dict[str, Any]:
    """One stored adjustment as the API shows it (with the name of who made it)."""
    user = db.get(User, row.created_by) if row.created_by else None
    return {"id": row.id, "trial_id": row.trial_id, "windows": row.windows, "originals": row.originals, "comment": row.comment,
            "created_at": row.created_at, "created_by": row.created_by, "created_by_name": user.username if user else None}


def windows_listing(db: Session, trial_id: int) -> dict[str, Any]:
    """The newest adjustment and every one, oldest first."""
    rows = list(db.scalars(select(TrialWindows).where(TrialWindows.trial_id == trial_id).order_by(TrialWindows.id)))
    history = [windows_out(db, r) for r in rows]
    return {"trial_id": trial_id, "current": history[-1] if history else None, "history": history}


def save_windows(db: Session, trial: StoredTrial, windows: Sequence[tuple[int, int]] | None, comment: str,
                 user_id: int | None) -> None:
    """Keep an adjustment (a new row, committed) after checking the analysis can use it.

    Raises
    ------
    Invalid
        For an unanalysable trial or windows outside the recording or refused by the analysis.
    """
    rec = analysable_recording(trial)
    pairs = None
    if windows is not None:
        if not windows:
            raise Invalid("give at least one window, or null for the detected windows", "windows", "Invalid windows")
        pairs = []
        for i, (a, b) in enumerate(windows):
            if not 0 <= a < b <= rec.n_rows:
                raise Invalid(f"window {i + 1} ({a}:{b}) must satisfy 0 <= start < stop <= {rec.n_rows}", f"windows.{i}",
                              "Invalid windows")
            pairs.append((int(a), int(b)))
        try:  # refuse windows the analysis cannot use, before they are kept (and warm the cache)
            cached_analysis(trial, rec, pairs, "default")
        except ValueError as exc:
            raise Invalid(f"{trial.filename}: {exc}", "windows", "Invalid windows") from None
    originals = [w.as_dict() for w in segment_recording(rec)]
    db.add(TrialWindows(trial_id=trial.id, windows=[list(p) for p in pairs] if pairs is not None else None,
                        originals=originals, comment=comment, created_by=user_id))
    db.commit()
