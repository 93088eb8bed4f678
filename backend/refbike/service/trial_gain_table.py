"""Which gain table was on the bike for a trial: what the bridge recorded, or what a person tagged.

A trial recorded through the service carries the bridge's provenance (``meta.recording.gain_table_hash``:
the table of the newest push the device confirmed). That is never overridden. An uploaded trial
has none; a person may tag it with a stored table (or with none: SIL only), as immutable rows of
which the newest wins. The review page compares trials run with a plain and with a compensated table.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from refbike.service.errors import Conflict, Invalid
from refbike.service.trial_store import get_trial
from refbike.store.models import StoredGainTable, StoredTrial, TrialGainTable

__all__ = ["recorded_hash", "trial_gain_tables", "trial_gain_table", "tag_trial"]


def recorded_hash(trial: StoredTrial) -> str | None:
    """The content hash of the table the bridge saw on the bike while recording (None: not recorded, or no table)."""
    rec = (trial.meta or {}).get("recording") if isinstance(trial.meta, dict) else None
    value = rec.get("gain_table_hash") if isinstance(rec, dict) else None
    return value if isinstance(value, str) else None


def _is_recorded(trial: StoredTrial) -> bool:
    return isinstance(trial.meta, dict) and isinstance(trial.meta.get("recording"), dict)


def trial_gain_tables(db: Session, trials: Iterable[StoredTrial]) -> dict[int, dict[str, Any]]:
    """Per trial id, ``{gain_table_id, content_hash, compensated, source, comment, created_at}`` (``schemas.TrialGainTableOut``)."""
    trials = list(trials)
    ids = [t.id for t in trials]
    tags: dict[int, TrialGainTable] = {}
    if ids:
        for row in db.scalars(select(TrialGainTable).where(TrialGainTable.trial_id.in_(ids)).order_by(TrialGainTable.id)):
            tags[row.trial_id] = row  # the newest wins
    hashes = {h for t in trials if (h := recorded_hash(t))}
    by_hash = {g.content_hash: g for g in db.scalars(select(StoredGainTable).where(StoredGainTable.content_hash.in_(hashes)))} if hashes else {}
    wanted = {tag.gain_table_id for tag in tags.values() if tag.gain_table_id is not None}
    by_id = {g.id: g for g in db.scalars(select(StoredGainTable).where(StoredGainTable.id.in_(wanted)))} if wanted else {}
    out: dict[int, dict[str, Any]] = {}
    for t in trials:
        base: dict[str, Any] = {"trial_id": t.id, "gain_table_id": None, "content_hash": None, "compensated": False,
                                "source": "none", "comment": "", "created_at": None}
        if _is_recorded(t):
            digest = recorded_hash(t)
            table = by_hash.get(digest) if digest else None
            base.update(source="recorded", content_hash=digest, created_at=t.created_at,
                        gain_table_id=table.id if table else None, compensated=bool(table is not None and table.compensation))
        elif t.id in tags:
            tag = tags[t.id]
            table = by_id.get(tag.gain_table_id) if tag.gain_table_id is not None else None
            base.update(source="tagged", comment=tag.comment, created_at=tag.created_at, gain_table_id=tag.gain_table_id,
                        content_hash=table.content_hash if table else None, compensated=bool(table is not None and table.compensation))
        out[t.id] = base
    return out


def trial_gain_table(db: Session, trial_id: int) -> dict[str, Any]:
    return trial_gain_tables(db, [get_trial(db, trial_id)])[trial_id]


def tag_trial(db: Session, trial_id: int, gain_table_id: int | None, comment: str, user_id: int) -> dict[str, Any]:
    """Say which table was on the bike for an uploaded trial (committed).

    Raises
    ------
    Conflict
        For a trial recorded through the service: the bridge's record stands.
    Invalid
        For a table that is not stored.
    """
    trial = get_trial(db, trial_id)
    if _is_recorded(trial):
        raise Conflict(f"trial {trial_id} was recorded through the bridge, which noted the table on the bike "
                       f"({(recorded_hash(trial) or 'none')[:12]}); that record is not changed", "trial_id")
    if gain_table_id is not None and db.get(StoredGainTable, gain_table_id) is None:
        raise Invalid(f"no gain table {gain_table_id}", "gain_table_id")
    db.add(TrialGainTable(trial_id=trial_id, gain_table_id=gain_table_id, comment=comment, created_by=user_id))
    db.commit()
    return trial_gain_table(db, trial_id)
