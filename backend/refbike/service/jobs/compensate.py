"""The ``compensate`` job: the compensated gain table of a diagnosis run, stored tied to the run.

The design solves take seconds (:func:`refbike.diagnosis.compensate.design_compensation`
re-designs every row against the sampled 100 Hz loop of the diagnosed model), so they run here
and never in a request.
"""

from __future__ import annotations

from typing import Any

from refbike.diagnosis.compensate import design_compensation
from refbike.diagnosis.safety_models import check_compensated
from refbike.dynamics.compensation import CompensationError
from refbike.service.diagnosis_model import LOOP_RATE_HZ, load_run, run_design, run_diagnosed_model
from refbike.service.encoding import plain
from refbike.service.errors import ServiceError
from refbike.service.gain_table_store import DEVICE_MAX_ROWS, compensation_record, store_table
from refbike.service.jobs.context import JobContext, JobFailed

__all__ = ["run"]


def run(ctx: JobContext) -> dict[str, Any]:
    """Design, gate-check and store the table; the result names the table and says what it predicts."""
    run_id = ctx.params["run_id"]
    with ctx.sessions() as db:
        try:
            row = load_run(db, run_id)
            dm = run_diagnosed_model(row)
            design = run_design(row)
        except ServiceError as exc:
            raise JobFailed(str(exc), exc.field) from None
        rev = row.design_revision
        rev_id, label = rev.id, f"design {rev.design_id} v{rev.version}"
    ctx.progress(0.05, "designing the compensated table against the diagnosed model")
    try:
        result = design_compensation(design, dm, rate_hz=LOOP_RATE_HZ)
    except (ValueError, CompensationError) as exc:
        raise JobFailed(f"the compensation cannot be designed: {exc}", "run_id") from None
    if result.table.speeds.size > DEVICE_MAX_ROWS:
        raise JobFailed(f"the compensated table has {result.table.speeds.size} rows; the device holds {DEVICE_MAX_ROWS}")
    ctx.progress(0.8, "checking it under the nominal and the diagnosed model")
    safety = check_compensated(design, dm, result, rate_hz=LOOP_RATE_HZ)
    record = compensation_record({"block": result.compensation.to_dict(), "diagnosis_run_id": run_id,
                                  "model": dm.source or "nominal", "predicted": plain(result.predicted),
                                  "uncompensable": result.uncompensable, "notes": result.notes})
    note = (f"compensated for diagnosis run {run_id} ({dm.source or 'no significant mismatch'}) from {label}; "
            + " ".join(result.notes))
    with ctx.sessions() as db:
        table, created = store_table(db, ctx.user_id, ctx.params["name"], result.table.speeds.tolist(),
                                     result.table.F_total.tolist(), result.table.G.tolist(),
                                     "\n".join(filter(None, [note, ctx.params.get("notes") or ""])), lambda: rev_id, record)
        table_id, digest = table.id, table.content_hash
    dumped = record.model_dump(mode="json")
    return plain({"run_id": run_id, "gain_table_id": table_id, "content_hash": digest, "created": created,
                  "compensation": record.block.contract(), "predicted": dumped.get("predicted"),
                  "uncompensable": dumped["uncompensable"], "notes": dumped["notes"], "safety": safety.to_dict()})
