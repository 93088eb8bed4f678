"""Pushing a gain table to the bicycle: stage in chunks, verify by read-back CRC, activate.

The bicycle keeps running its previous table until ACTIVATE swaps in a staged image that it
verified whole (length, CRC-32 and content). Whatever fails, ``push_table`` returns a
``PushResult`` saying so; once ACTIVATE has been sent it reads the device status to report what
the bike really runs, instead of trusting a reply that may have been lost.
"""

from __future__ import annotations

import datetime as _dt
import random
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from enum import Enum
from typing import Any

from device_bridge.errors import (
    BridgeError,
    DeviceNack,
    DeviceRebooted,
    LinkLost,
    LinkTimeout,
    MessageError,
    PushError,
    SchemaMismatch,
)
from device_bridge.framing import crc32
from device_bridge.messages import (
    CHUNK_DATA_MAX,
    PROTOCOL_VERSION,
    Ack,
    Activate,
    ControllerMode,
    Hello,
    HelloReply,
    Nack,
    NackCode,
    Rollback,
    SetController,
    StageAck,
    StageBegin,
    StageChunk,
    StatusReply,
    StatusRequest,
    Verify,
    VerifyReply,
)
from device_bridge.table import COMPENSATED_SCHEMA_ID, TABLE_SCHEMA_ID, DeviceImage
from device_bridge.transport import SerialTransport

__all__ = [
    "PushOutcome",
    "PushProgress",
    "PushResult",
    "connect",
    "read_status",
    "push_table",
    "rollback",
    "set_controller",
]



class PushOutcome(str, Enum):  # noqa: UP042 - keeps str() as today's job results show it
    """How a push ended."""

    ACTIVATED = "activated"  # the device confirmed it runs the new table
    FAILED = "failed"  # the previous table stays active (confirmed, or ACTIVATE never sent)
    UNCONFIRMED = "unconfirmed"  # ACTIVATE sent, link lost: the bike runs the old or new table, whole


@dataclass(frozen=True)
class PushProgress:
    """Handed to the progress callback after every step.

    Attributes
    ----------
    stage : str
        ``"connect"``, ``"stage"``, ``"verify"``, ``"activate"``, ``"confirm"`` or ``"done"``.
    bytes_done, bytes_total : int
        Image bytes the device acknowledged, and the image size.
    fraction : float
        Overall progress, 0..1.
    """

    stage: str
    bytes_done: int
    bytes_total: int
    fraction: float


@dataclass(frozen=True)
class PushResult:
    """The record of one push, for the service's push log.

    Attributes
    ----------
    who : str
        The person or process that asked for the push.
    started_at : str
        UTC start time, ISO 8601.
    duration_s : float
        Wall-clock duration, s (monotonic clock).
    table_hash : str
        ``DeviceImage.content_hash`` of the pushed table.
    image_crc : int
        CRC-32 of the table image (what the device reports as active when it runs it).
    n_rows : int
        Rows in the table.
    outcome : PushOutcome
    verified : bool
        The device's read-back CRC matched and it declared the staged image whole and valid.
    active_crc_before, active_crc_after : int or None
        Active-table CRC the device reported before and after (None: not read).
    reason : str
        Empty on success; otherwise what went wrong, and who detected it.
    error_type : str
        Name of the exception class that ended the push, or empty.
    firmware_version : str
    boot_id : int or None
    retries, reconnects : int
        Transport retries and reconnections during this push.
    """

    who: str
    started_at: str
    duration_s: float
    table_hash: str
    image_crc: int
    n_rows: int
    outcome: PushOutcome
    verified: bool
    active_crc_before: int | None
    active_crc_after: int | None
    reason: str = ""
    error_type: str = ""
    firmware_version: str = ""
    boot_id: int | None = None
    retries: int = 0
    reconnects: int = 0

    @property
    def ok(self) -> bool:
        return self.outcome is PushOutcome.ACTIVATED

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (outcome as its string value)."""
        record = asdict(self)
        record["outcome"] = self.outcome.value
        return record


ProgressCallback = Callable[[PushProgress], Any]


def connect(transport: SerialTransport, table_schema_id: int = TABLE_SCHEMA_ID) -> HelloReply:
    """Exchange HELLO for tables of ``table_schema_id``; raises ``SchemaMismatch`` if the device
    speaks another protocol or cannot run that table layout (an old firmware asked for a
    compensated table refuses it here, before anything is staged)."""
    try:
        reply = transport.request(Hello(PROTOCOL_VERSION, table_schema_id), HelloReply)
    except DeviceNack as exc:
        if exc.code != NackCode.SCHEMA_MISMATCH:
            raise
        version, schema = exc.detail >> 16, exc.detail & 0xFFFF
        what = " (it cannot run a compensation block)" if table_schema_id == COMPENSATED_SCHEMA_ID else ""
        raise SchemaMismatch(
            f"device speaks protocol {version} up to table schema {schema}{what}; "
            f"host asked for protocol {PROTOCOL_VERSION} schema {table_schema_id}"
        ) from exc
    if reply.protocol_version != PROTOCOL_VERSION or reply.table_schema_id != table_schema_id:
        raise SchemaMismatch(
            f"device speaks protocol {reply.protocol_version} schema {reply.table_schema_id}, "
            f"host speaks protocol {PROTOCOL_VERSION} schema {table_schema_id}"
        )
    return reply


def read_status(transport: SerialTransport) -> StatusReply:
    """The device's tables, controller mode and loop counter."""
    return transport.request(StatusRequest(), StatusReply)


def rollback(transport: SerialTransport) -> int:
    """Swap the previous table back in; return the CRC-32 of the table now active."""
    return transport.request(Rollback(), Ack).value


def set_controller(transport: SerialTransport, mode: ControllerMode) -> None:
    """Switch the fork between SIL only and the active gain table."""
    transport.request(SetController(int(mode)), Ack)


class _Push:
    """State of one push in progress (kept out of ``push_table`` to keep each step short)."""

    def __init__(self, transport: SerialTransport, table: DeviceImage, progress: ProgressCallback | None, chunk_size: int, window: int) -> None:
        self.transport = transport
        self.image = table.to_image()
        self.crc = crc32(self.image)
        self.n_rows = table.n_rows
        self.schema_id = table.schema_id
        self.progress = progress
        self.chunk_size = chunk_size
        self.window = window
        self.max_setbacks = transport.retries * max(4, len(self.image) // chunk_size)
        self.transfer_id = random.randrange(1, 0x10000)
        self.hello: HelloReply | None = None
        self.verified = False
        self.activate_sent = False
        self.before: StatusReply | None = None

    def report(self, stage: str, done: int) -> None:
        if self.progress is None:
            return
        weights = {"connect": 0.0, "stage": 0.9, "verify": 0.93, "activate": 0.96, "confirm": 0.99, "done": 1.0}
        fraction = 0.9 * done / len(self.image) if stage == "stage" else weights[stage]
        self.progress(PushProgress(stage, done, len(self.image), fraction))

    def run(self) -> StatusReply:
        self.report("connect", 0)
        self.hello = connect(self.transport, self.schema_id)
        self.before = read_status(self.transport)
        self.stage()
        self.verify()
        self.activate_sent = True
        self.report("activate", len(self.image))
        ack = self.transport.request(Activate(self.transfer_id, self.crc), Ack)
        if ack.value != self.crc:
            raise MessageError(f"ACTIVATE acknowledged with CRC 0x{ack.value:08x}")
        self.report("confirm", len(self.image))
        return read_status(self.transport)

    def stage(self) -> None:
        """Send the image with up to ``window`` chunks in flight, going back to the offset the
        device holds after any loss (go-back-N); every resend counts against the retries."""
        total = len(self.image)
        self.request_stage(StageBegin(self.transfer_id, self.n_rows, total, self.crc))
        transport = self.transport
        frame_bytes = min(self.chunk_size, total) + 16
        confirmed = next_offset = 0
        in_flight: dict[int, int] = {}  # seq -> end offset of its chunk
        setbacks = 0
        reconnects_left = transport.reconnect_attempts
        while confirmed < total:
            try:
                while len(in_flight) < self.window and next_offset < total:
                    data = self.image[next_offset : next_offset + self.chunk_size]
                    seq = transport.submit(StageChunk(self.transfer_id, next_offset, data))
                    next_offset += len(data)
                    in_flight[seq] = next_offset
                got = transport.collect(in_flight, transport.reply_deadline(frame_bytes * len(in_flight)))
            except LinkLost:
                reconnects_left -= 1
                if reconnects_left < 0:
                    raise
                got = None
            if got is not None:
                seq, reply = got
                in_flight.pop(seq, None)
                if isinstance(reply, StageAck) and reply.transfer_id == self.transfer_id:
                    confirmed = max(confirmed, reply.received_bytes)
                    self.report("stage", confirmed)
                    continue
                if not (isinstance(reply, Nack) and reply.code == NackCode.OUT_OF_ORDER):
                    if isinstance(reply, Nack):
                        raise DeviceNack(reply.request_type, reply.code, reply.detail)
                    raise MessageError(f"STAGE_CHUNK answered by {reply!r}")
                confirmed = max(confirmed, reply.detail)
            # a chunk or its reply was lost: go back to what the device holds
            setbacks += 1
            transport.stats.retries += 1
            if setbacks > self.max_setbacks:
                raise LinkTimeout(f"staging made no progress after {setbacks} resends")
            in_flight.clear()
            next_offset = confirmed

    def request_stage(self, message: StageBegin | StageChunk) -> int:
        ack = self.transport.request(message, StageAck)
        if ack.transfer_id != self.transfer_id:
            raise MessageError(f"staging ack for transfer {ack.transfer_id}, expected {self.transfer_id}")
        return ack.received_bytes

    def verify(self) -> None:
        self.report("verify", len(self.image))
        reply = self.transport.request(Verify(self.transfer_id), VerifyReply)
        if reply.transfer_id != self.transfer_id or reply.received_bytes != len(self.image):
            raise MessageError(f"device holds {reply.received_bytes} of {len(self.image)} bytes")
        if reply.computed_crc != self.crc:
            raise MessageError(f"read-back CRC 0x{reply.computed_crc:08x} != 0x{self.crc:08x}")
        if not reply.verified:
            raise MessageError("device did not accept the staged image as a valid table")
        self.verified = True

    def confirm_after_failure(self) -> StatusReply | None:
        """Best-effort status read after an error (the transport's own retries apply)."""
        try:
            return read_status(self.transport)
        except BridgeError:
            return None


def push_table(
    transport: SerialTransport,
    table: DeviceImage,
    *,
    who: str,
    progress: ProgressCallback | None = None,
    chunk_size: int = CHUNK_DATA_MAX,
    window: int = 3,
    raise_on_failure: bool = False,
) -> PushResult:
    """Stage, verify and activate ``table`` on the device behind ``transport``.

    Parameters
    ----------
    transport : SerialTransport
    table : DeviceImage
    who : str
        Recorded in the result (user name or process).
    progress : callable, optional
        Called with a ``PushProgress`` after each step.
    chunk_size : int
        Image bytes per STAGE_CHUNK, 1..``CHUNK_DATA_MAX``.
    window : int
        STAGE_CHUNK requests in flight at once (1: stop-and-wait).
    raise_on_failure : bool
        Raise ``PushError`` (carrying the result) instead of returning a failed result.

    Returns
    -------
    PushResult
        Never raises for link or device faults unless ``raise_on_failure``.
    """
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    if not 1 <= chunk_size <= CHUNK_DATA_MAX:
        raise ValueError(f"chunk_size must be 1..{CHUNK_DATA_MAX}, got {chunk_size}")
    started_at = _dt.datetime.now(_dt.UTC).isoformat()
    t0 = time.monotonic()
    retries0, reconnects0 = transport.stats.retries, transport.stats.reconnects
    boots0 = len(transport.stats.boot_notices)
    push = _Push(transport, table, progress, chunk_size, window)
    after: StatusReply | None = None
    reason, error_type = "", ""
    try:
        with transport.lock:
            after = push.run()
        if len(transport.stats.boot_notices) > boots0 and after.active_crc != push.crc:
            raise DeviceRebooted("device rebooted during the push")
    except (BridgeError, OSError) as exc:
        reason, error_type = f"{type(exc).__name__}: {exc}", type(exc).__name__
        after = push.confirm_after_failure()
    if after is not None and after.active_crc == push.crc and after.active_rows == push.n_rows and push.activate_sent:
        outcome = PushOutcome.ACTIVATED
    elif push.activate_sent and after is None:
        outcome = PushOutcome.UNCONFIRMED
    else:
        outcome = PushOutcome.FAILED
        if not reason:
            reason = "device does not report the new table as active"
    if outcome is PushOutcome.ACTIVATED:
        reason = error_type = ""
    result = PushResult(
        who=who,
        started_at=started_at,
        duration_s=time.monotonic() - t0,
        table_hash=table.content_hash,
        image_crc=push.crc,
        n_rows=push.n_rows,
        outcome=outcome,
        verified=push.verified,
        active_crc_before=None if push.before is None else push.before.active_crc,
        active_crc_after=None if after is None else after.active_crc,
        reason=reason,
        error_type=error_type,
        firmware_version="" if push.hello is None else push.hello.firmware_version,
        boot_id=None if after is None else after.boot_id,
        retries=transport.stats.retries - retries0,
        reconnects=transport.stats.reconnects - reconnects0,
    )
    if result.ok:
        push.report("done", len(push.image))
    if raise_on_failure and not result.ok:
        raise PushError(f"push {outcome.value}: {reason}", result)
    return result
