"""The ``push`` job: stage, verify and activate a gain table on a device (``device_bridge.push``).

A compensated table goes as table schema 2 (the rows, then its compensation block); a firmware
that speaks only schema 1 refuses it at HELLO, and the push fails saying so.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from device_bridge.push import PushOutcome, push_table
from device_bridge.table import DeviceImage
from device_bridge.transport import SerialTransport
from refbike.service.encoding import plain
from refbike.service.gain_table_store import compensation_record
from refbike.service.jobs.context import JobCancelled, JobContext, JobFailed
from refbike.store.models import Device, Push, StoredGainTable, User, utcnow

__all__ = ["run"]


def run(ctx: JobContext) -> dict[str, Any]:
    """Push the job's table; the push row records the outcome (``succeeded``, ``unconfirmed``, ``failed``)."""
    with ctx.sessions() as db:
        row = db.get(Push, ctx.params["push_id"])
        if row is None:
            raise JobFailed(f"no push {ctx.params['push_id']}", "push_id")
        device, table = db.get(Device, row.device_id), db.get(StoredGainTable, row.gain_table_id)
        user = db.get(User, row.user_id) if row.user_id else None
        serial_url, who = device.serial_url, user.username if user else "refbike"
        speeds, F, G = table.speeds, table.F_total, table.G
        block = compensation_record(table.compensation).block.contract() if table.compensation else None
    result: Any = None
    try:
        if block is None:
            image = DeviceImage(np.asarray(speeds), np.asarray(F), np.asarray(G))
        else:  # table schema 2: the rows and the compensation block; a schema-1 firmware refuses it at HELLO
            image = DeviceImage.from_contract({"speeds": speeds, "F_total": F, "G": G, "compensation": block})
        with SerialTransport(serial_url) as transport:
            result = push_table(transport, image, who=who, progress=lambda p: ctx.progress(0.05 + 0.9 * p.fraction, p.stage))
        outcome = {PushOutcome.ACTIVATED: "succeeded", PushOutcome.UNCONFIRMED: "unconfirmed"}.get(result.outcome, "failed")
        detail = result.reason or f"activated table sha256 {ctx.params.get('table_hash', '')[:12]} (image crc {result.image_crc:#010x})"
    except JobCancelled:
        outcome, detail = "failed", "cancelled before the table was sent"
    except Exception as exc:  # a bad URL, a refused table or a dead port is an outcome to record
        outcome, detail = "failed", f"{type(exc).__name__}: {exc}"
    with ctx.sessions() as db:
        row = db.get(Push, ctx.params["push_id"])
        row.outcome, row.detail, row.finished_at = outcome, detail[:4000], utcnow()
        db.commit()
    done = plain(result)
    if isinstance(done, dict) and "table_hash" in done:
        # the bridge's hash is of the firmware image; the table's one hash is the service's content_hash
        done["image_sha256"] = done.pop("table_hash")
    report = {"push_id": ctx.params["push_id"], "outcome": outcome, "detail": detail, "result": done,
              "table_hash": ctx.params.get("table_hash"), "safety": ctx.params.get("safety")}
    if outcome == "failed":
        raise JobFailed(detail)
    return report
