"""The ``record`` job: record a trial from a device into the trial store.

The job connects to the device's serial URL, optionally sets the treadmill speed (simulated bike),
the controller state (SIL only or gain table) and drives perturbations (impulses or a sine,
simulated bike only), records framed telemetry (``FramedTelemetryRecorder``) or, for a device
marked as legacy CSV, the existing firmware's plain CSV stream (``CsvStreamRecorder``), until a
stop request or its duration, and stores the Teensy log as a trial exactly as an upload would be
stored (bytes verbatim with their sha256, metadata parsed by the upload's parser).

Nothing half-written: the recorder writes ``<name>.part`` in a temporary folder and renames it when
complete; the trial row is inserted only once the whole file has been read back and parsed. A
cancel (``POST /api/jobs/{id}/cancel``) discards the recording; a stop
(``POST /api/recordings/{id}/stop``) ends it and stores it.

A device is legacy CSV when the request says ``legacy_csv: true`` or its notes contain the word
``legacy-csv``; such firmware answers no requests, so no speed, controller or perturbation
commands are sent to it.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from sqlalchemy import select, update

from device_bridge.errors import BridgeError, DeviceNack
from device_bridge.messages import Ack, ControllerMode, Hello, HelloReply, Perturb, PerturbationKind, SimSetSpeed
from device_bridge.push import set_controller
from device_bridge.telemetry import CsvStreamRecorder, FramedTelemetryRecorder
from device_bridge.transport import SerialTransport
from refbike.service.device_reachability import is_legacy_csv
from refbike.service.errors import ServiceError
from refbike.service.job_params import MAX_DURATION_S
from refbike.service.job_queue import temp_prefix
from refbike.service.jobs.context import JobCancelled, JobContext, JobFailed
from refbike.service.trial_store import store_trial
from refbike.store.models import Device, Job, Push, StoredGainTable
from refbike.trials.filenames import trial_file_name

__all__ = ["run", "is_legacy_csv"]

_TICK_S = 0.2
#: impulse pushes as the analysis expects them: 4 N m s (about 0.5 rad/s of lean rate), the bike at rest
#: for 3 s before each, 8 s apart
_IMPULSE_DEFAULTS = {"amplitude": 40.0, "duration_s": 0.1, "every_s": 8.0, "first_s": 3.5}
_SINE_DEFAULTS = {"amplitude": 1.0, "first_s": 1.0}


def _signals(ctx: JobContext) -> tuple[bool, bool]:
    """(cancelled, stop requested) as stored in the job row now."""
    with ctx.sessions() as db:
        job = db.get(Job, ctx.job_id)
        if job is None or job.status != "running" or (ctx.worker is not None and job.worker != ctx.worker):
            return True, False  # gone, or released after its lease was lost
        return bool(job.cancel_requested), bool(job.stop_requested)


def _report(ctx: JobContext, seconds: float, rows: int, duration: float | None, note: str = "") -> None:
    with ctx.sessions() as db:
        db.execute(update(Job).where(Job.id == ctx.job_id, Job.status == "running").values(
            progress=min(seconds / duration, 0.99) if duration else 0.0,
            message=f"{seconds:.1f} s recorded, {rows} rows" + (f"; {note}" if note else ""),
            result={"seconds_recorded": round(seconds, 2), "rows": rows, "recording": True}))
        db.commit()


class _Perturber:
    """Sends the perturbation schedule (simulated bike: PERTURB) while recording."""

    def __init__(self, link: Any, spec: dict[str, Any] | None, kind: str, frequency_hz: float | None,
                 duration: float | None) -> None:
        self.link, self.sent, self.errors = link, 0, []
        self.spec = None
        if spec and spec.get("kind", kind) not in (None, "none"):
            pkind = spec.get("kind") or kind
            base = _IMPULSE_DEFAULTS if pkind == "impulse" else _SINE_DEFAULTS
            self.spec = {**base, **{k: v for k, v in spec.items() if v is not None}, "kind": pkind}
            if pkind == "sine":
                self.spec.setdefault("frequency_hz", frequency_hz)
                if self.spec.get("frequency_hz") is None:
                    raise JobFailed("a sine perturbation needs a frequency", "perturbation.frequency_hz")
                self.spec.setdefault("duration_s", (duration or MAX_DURATION_S) - float(self.spec["first_s"]))
        self._next = float(self.spec["first_s"]) if self.spec else None

    def tick(self, elapsed: float, remaining: float | None) -> None:
        if self.spec is None or self._next is None or elapsed < self._next:
            return
        s = self.spec
        try:
            if s["kind"] == "impulse":
                # no push that could not settle before the end: its window would be cut
                if remaining is None or remaining > 2.0:
                    self.link.request(Perturb(PerturbationKind.IMPULSE, float(s["amplitude"]), 0.0, float(s["duration_s"])), Ack)
                    self.sent += 1
                self._next += float(s["every_s"])
            else:
                self.link.request(Perturb(PerturbationKind.SINE, float(s["amplitude"]), float(s["frequency_hz"]),
                                          float(s["duration_s"])), Ack)
                self.sent += 1
                self._next = None
        except BridgeError as exc:  # real firmware answers UNSUPPORTED: record without perturbations
            self.errors.append(f"{type(exc).__name__}: {exc}")
            self._next = None


def _identify(link: Any) -> str | None:
    """The firmware version the device reports in its HELLO reply (None when it does not answer one)."""
    try:
        return link.request(Hello(), HelloReply).firmware_version or None
    except BridgeError:
        return None


def _configure(link: Any, speed_mps: float, controller: str, provenance: dict[str, Any]) -> list[str]:
    """Treadmill speed (simulator only) and controller state; returns notes on what was refused.
    Whether the device took the treadmill speed tells a simulated bike from a real one."""
    notes = []
    try:
        link.request(SimSetSpeed(float(speed_mps)), Ack)
        provenance["simulated"] = True
    except DeviceNack:  # real firmware: the treadmill sets the speed
        notes.append("speed not set (not a simulator)")
        provenance["simulated"] = False
    try:
        set_controller(link, ControllerMode.TABLE if controller == "mm" else ControllerMode.SIL)
    except DeviceNack as exc:
        if controller == "mm":
            raise JobFailed(f"the device refused to switch the gain table on ({exc}); push a gain table first",
                            "controller") from None
        raise
    return notes


def run(ctx: JobContext) -> dict[str, Any]:
    """Record a trial from a device and store it (see the module docstring)."""
    p = ctx.params
    kind, controller, speed = p["kind"], p["controller"], float(p["speed_mps"])
    frequency = p.get("frequency_hz")
    duration = float(p["duration_s"]) if p.get("duration_s") else None
    limit = duration or MAX_DURATION_S
    with ctx.sessions() as db:
        device = db.get(Device, p["device_id"])
        if device is None:
            raise JobFailed(f"no device {p['device_id']}", "device_id")
        url, device_name, legacy = device.serial_url, device.name, is_legacy_csv(device, p.get("legacy_csv"))
        # the table on the bike: the newest push the device confirmed
        pushed = db.scalar(select(StoredGainTable.content_hash).join(Push, Push.gain_table_id == StoredGainTable.id)
                           .where(Push.device_id == device.id, Push.outcome == "succeeded").order_by(Push.id.desc()).limit(1))
    provenance: dict[str, Any] = {"simulated": None, "firmware": None, "gain_table_hash": pushed}
    filename = trial_file_name(kind, controller, speed, frequency)
    notes: list[str] = []
    stopped_by = "duration"
    with tempfile.TemporaryDirectory(prefix=temp_prefix(ctx.job_id, ctx.sessions)) as tmp:
        path = Path(tmp) / filename
        link = None
        recorder: Any = None
        gaps = None
        try:
            if legacy:
                recorder = CsvStreamRecorder(url)
                recorder.start(path)
                perturber = _Perturber(None, None, kind, frequency, duration)
                if p.get("perturbation"):
                    notes.append("legacy CSV firmware takes no commands: no perturbations sent")
            else:
                link = SerialTransport(url).open()
                provenance["firmware"] = _identify(link)
                notes += _configure(link, speed, controller, provenance)
                perturber = _Perturber(link, p.get("perturbation"), kind, frequency, duration)
                recorder = FramedTelemetryRecorder(link)
                recorder.start(path)
            t0 = time.monotonic()
            last_report = -1.0
            while True:
                elapsed = time.monotonic() - t0
                if elapsed >= limit:
                    break
                cancelled, stop = _signals(ctx)
                if cancelled:
                    raise JobCancelled()
                if stop:
                    stopped_by = "stop request"
                    break
                if recorder.error is not None:
                    raise JobFailed(f"the link to {device_name} failed while recording: {recorder.error}")
                perturber.tick(elapsed, None if duration is None else duration - elapsed)
                if elapsed - last_report >= 0.5:
                    _report(ctx, elapsed, recorder.rows, duration)
                    last_report = elapsed
                time.sleep(min(_TICK_S, max(0.0, limit - elapsed)))
            seconds = time.monotonic() - t0
            gaps = getattr(recorder, "gaps", None)
            final = recorder.stop()
            recorder = None
            content = final.read_bytes()
        except BridgeError as exc:
            raise JobFailed(f"{device_name} ({url}): {type(exc).__name__}: {exc}", "device_id") from None
        finally:
            if recorder is not None and getattr(recorder, "writer", None) is not None:
                try:
                    recorder.stop()  # closes the stream; the file dies with the temporary folder
                except Exception:  # noqa: BLE001 - already failing
                    pass
            if link is not None:
                link.close()
    rows = content.count(b"\n") - 1
    if rows <= 0:
        raise JobFailed(f"no telemetry arrived from {device_name} ({url}) in {seconds:.1f} s", "device_id")
    info = {"device_id": p["device_id"], "device": device_name, "job_id": ctx.job_id, "source": "csv" if legacy else "frames",
            "seconds": round(seconds, 2), "rows": rows, "gaps": gaps,
            "stopped_by": stopped_by, "perturbations_sent": perturber.sent, "notes": notes + perturber.errors, **provenance}
    # a recording never borrows a real file's name: the job and whether it was simulated lead it
    filename = f"{'sim' if provenance['simulated'] else 'rec'}{ctx.job_id:04d}_{filename}"
    with ctx.sessions() as db:
        try:
            row = store_trial(db, content, filename, ctx.user_id, kind=kind, controller=controller, speed_mps=speed,
                              frequency_hz=frequency, extra_meta={"recording": info})
        except ServiceError as exc:
            raise JobFailed(f"the recording was not stored: {exc}") from None
        trial_id, digest = row.id, row.sha256
    return {"trial_id": trial_id, "filename": filename, "sha256": digest, "seconds_recorded": round(seconds, 2),
            "rows": rows, "recording": False, **{k: info[k] for k in ("source", "stopped_by", "perturbations_sent", "notes")}}
