"""The simulated bike's firmware: the protocol engine and the 100 Hz loop, with no I/O.

``SimulatedFirmware.receive(bytes)`` returns the frames to send back; ``tick()`` runs one loop
and returns the telemetry frame (if streaming). The link (``server.py``) moves the bytes and
injects faults; tests can also drive this class directly.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass

from device_bridge.errors import MessageError
from device_bridge.framing import Frame, FrameDecoder, encode_frame
from device_bridge.messages import (
    CHUNK_DATA_MAX,
    PROTOCOL_VERSION,
    Ack,
    Activate,
    BootNotice,
    ControllerMode,
    Hello,
    HelloReply,
    Message,
    MessageType,
    Nack,
    NackCode,
    Perturb,
    PerturbationKind,
    Rollback,
    SetController,
    SimInjectFault,
    SimSetSpeed,
    StageAck,
    StageBegin,
    StageChunk,
    StatusReply,
    StatusRequest,
    Telemetry,
    TelemetryControl,
    Verify,
    VerifyReply,
    encode_message,
    unpack_body,
)
from device_bridge.simbike.bicycle import SimulatedBicycle
from device_bridge.simbike.table_store import StoredTable, StoreRefusal, TableStore
from device_bridge.table import MAX_ROWS, SUPPORTED_SCHEMA_IDS

__all__ = ["FIRMWARE_VERSION", "Flash", "SimulatedFirmware"]

FIRMWARE_VERSION = "simbike-1.0 (refbike device_bridge)"


@dataclass
class Flash:
    """What survives a reboot: the active and previous tables (written at each swap)."""

    active: StoredTable | None = None
    previous: StoredTable | None = None


class SimulatedFirmware:
    """Protocol engine and control loop of the simulated bike.

    Parameters
    ----------
    bicycle : SimulatedBicycle or None
        The plant; None runs the protocol only (fast tests), telemetry then carries zeros.
    flash : Flash, optional
        Persistent storage shared across reboots.
    seed : int or None
        Seeds the boot ids.
    schemas : tuple of int
        Table layouts it runs; ``(1,)`` emulates a firmware from before the compensation block.
    """

    def __init__(self, bicycle: SimulatedBicycle | None = None, flash: Flash | None = None, seed: int | None = None,
                 schemas: tuple[int, ...] = SUPPORTED_SCHEMA_IDS) -> None:
        if not schemas or any(s not in SUPPORTED_SCHEMA_IDS for s in schemas):
            raise ValueError(f"schemas: each must be one of {SUPPORTED_SCHEMA_IDS}, got {schemas}")
        self.schemas = tuple(sorted(schemas))
        self.bicycle = bicycle
        self.flash = flash or Flash()
        self.rng = random.Random(seed)
        self.activations: list[bytes] = []  # every image ever swapped in, across reboots
        self.boot_count = 0
        self.fault_handler: Callable[[int, float], bool] | None = None  # set by the link server
        self.boot()

    def boot(self) -> bytes:
        """(Re)start: restore tables from flash, forget staging and the reply cache.

        Returns
        -------
        bytes
            The BOOT_NOTICE frame to send.
        """
        self.boot_count += 1
        self.boot_id = self.rng.getrandbits(32)
        self.store = TableStore(active=self.flash.active, previous=self.flash.previous, schemas=self.schemas)
        self.store.activations = self.activations
        self.decoder = FrameDecoder()
        self.mode = ControllerMode.SIL
        self.telemetry_on = False
        self.loop_count = 0
        self.tx_seq = 0
        self._cache_key: tuple[int, int, bytes] | None = None
        self._cache_reply = b""
        return self._unsolicited(BootNotice(self.boot_id))

    # -- link side ---------------------------------------------------------------------------
    def receive(self, data: bytes) -> list[bytes]:
        """Consume received bytes; return the reply frames (wire bytes) to send."""
        return [self.handle(frame) for frame in self.decoder.feed(data)]

    def handle(self, frame: Frame) -> bytes:
        """Execute one request frame (or answer a resend from the cache) and return the reply."""
        key = (frame.seq, frame.msg_type, frame.body)
        if key == self._cache_key:
            return self._cache_reply
        try:
            request = unpack_body(frame.msg_type, frame.body)
            reply = self.execute(request)
        except MessageError:
            reply = Nack(frame.msg_type, NackCode.BAD_MESSAGE)
        except StoreRefusal as refusal:
            reply = Nack(frame.msg_type, refusal.code, refusal.detail)
        wire = encode_message(reply, frame.seq)
        self._cache_key, self._cache_reply = key, wire
        return wire

    def execute(self, request: Message) -> Message:  # noqa: C901 - one branch per message type
        """Run one decoded request; raise ``StoreRefusal`` to NACK it."""
        store = self.store
        if isinstance(request, Hello):
            if request.protocol_version != PROTOCOL_VERSION or request.table_schema_id not in self.schemas:
                raise StoreRefusal(NackCode.SCHEMA_MISMATCH, (PROTOCOL_VERSION << 16) | max(self.schemas))
            return HelloReply(PROTOCOL_VERSION, request.table_schema_id, MAX_ROWS, CHUNK_DATA_MAX, self.boot_id, FIRMWARE_VERSION)
        if isinstance(request, StatusRequest):
            return self.status()
        if isinstance(request, StageBegin):
            store.begin(request.transfer_id, request.n_rows, request.total_bytes, request.image_crc)
            return StageAck(request.transfer_id, 0)
        if isinstance(request, StageChunk):
            held = store.write(request.transfer_id, request.offset, request.data)
            return StageAck(request.transfer_id, held)
        if isinstance(request, Verify):
            held, computed, verified = store.verify(request.transfer_id)
            return VerifyReply(request.transfer_id, held, computed, int(verified))
        if isinstance(request, Activate):
            crc = store.activate(request.transfer_id, request.image_crc)
            self._persist()
            return Ack(MessageType.ACTIVATE, crc)
        if isinstance(request, Rollback):
            crc = store.rollback()
            self._persist()
            return Ack(MessageType.ROLLBACK, crc)
        if isinstance(request, SetController):
            mode = self._controller_mode(request.mode)
            self.mode = mode
            return Ack(MessageType.SET_CONTROLLER, int(mode))
        if isinstance(request, TelemetryControl):
            self.telemetry_on = bool(request.enabled)
            return Ack(MessageType.TELEMETRY_CONTROL, int(self.telemetry_on))
        if isinstance(request, Perturb):
            return self._perturb(request)
        if isinstance(request, SimSetSpeed):
            if self.bicycle is None or not 0.0 <= request.speed <= 15.0:
                raise StoreRefusal(NackCode.UNSUPPORTED)
            self.bicycle.set_speed(request.speed)
            return Ack(MessageType.SIM_SET_SPEED, 0)
        if isinstance(request, SimInjectFault):
            if self.fault_handler is None or not self.fault_handler(request.fault, request.value):
                raise StoreRefusal(NackCode.UNSUPPORTED, request.fault)
            return Ack(MessageType.SIM_INJECT_FAULT, request.fault)
        raise StoreRefusal(NackCode.UNSUPPORTED)

    def status(self) -> StatusReply:
        active, previous = self.store.active, self.store.previous
        return StatusReply(
            boot_id=self.boot_id,
            controller_mode=int(self.mode),
            active_crc=0 if active is None else active.crc,
            active_rows=0 if active is None else active.table.n_rows,
            previous_crc=0 if previous is None else previous.crc,
            previous_rows=0 if previous is None else previous.table.n_rows,
            staging_state=int(self.store.state),
            telemetry_on=int(self.telemetry_on),
            transfer_id=self.store.transfer_id,
            loop_count=self.loop_count & 0xFFFFFFFF,
        )

    def _controller_mode(self, raw: int) -> ControllerMode:
        try:
            mode = ControllerMode(raw)
        except ValueError:
            raise StoreRefusal(NackCode.BAD_MESSAGE, raw) from None
        if mode == ControllerMode.TABLE and self.store.active is None:
            raise StoreRefusal(NackCode.INVALID_TABLE)
        return mode

    def _perturb(self, request: Perturb) -> Message:
        if self.bicycle is None:
            raise StoreRefusal(NackCode.UNSUPPORTED)
        if not (0.0 < request.duration <= 600.0 and abs(request.amplitude) <= 50.0):
            raise StoreRefusal(NackCode.BAD_MESSAGE)
        if request.kind == PerturbationKind.IMPULSE:
            self.bicycle.impulse(request.amplitude, request.duration)
        elif request.kind == PerturbationKind.SINE and 0.0 < request.frequency <= 20.0:
            self.bicycle.sine(request.amplitude, request.frequency, request.duration)
        else:
            raise StoreRefusal(NackCode.BAD_MESSAGE, request.kind)
        return Ack(MessageType.PERTURB, request.kind)

    def _persist(self) -> None:
        self.flash.active, self.flash.previous = self.store.active, self.store.previous

    def _unsolicited(self, message: Message) -> bytes:
        self.tx_seq = (self.tx_seq + 1) & 0xFFFF
        return encode_frame(int(message.TYPE), self.tx_seq, message.pack())

    # -- control loop ------------------------------------------------------------------------
    def tick(self) -> tuple[float, ...] | None:
        """Run one 100 Hz loop; return its 13-column log row (None without a bicycle)."""
        self.loop_count += 1
        if self.bicycle is None:
            return None
        active = self.store.active  # read once: the swap can only happen between loops
        table = None if active is None else active.table
        mode = self.mode if table is not None else ControllerMode.SIL
        return self.bicycle.step(mode, table)

    def telemetry_frame(self, row: tuple[float, ...]) -> bytes:
        """The TELEMETRY frame carrying ``row``."""
        return self._unsolicited(Telemetry(self.loop_count & 0xFFFFFFFF, row))
