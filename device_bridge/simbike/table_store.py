"""Device-side table store of the simulated bike: the same rules as ``firmware/table_store.hpp``.

Three slots: *active* (what the 100 Hz loop reads), *previous* (for rollback) and *staging*.
Chunks must arrive in order; VERIFY marks the staging slot verified only when it is whole, its
CRC-32 equals the one STAGE_BEGIN announced and the rows are a valid table; ACTIVATE swaps it in
with a single reference assignment, so the loop sees the old table or the new one, never a mix.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from device_bridge.framing import crc32
from device_bridge.messages import NackCode, StagingState
from device_bridge.table import MAX_ROWS, SUPPORTED_SCHEMA_IDS, DeviceImage, image_schema, validate_image

__all__ = ["StoreRefusal", "StoredTable", "TableStore"]


class StoreRefusal(Exception):
    """A request the store refuses; becomes a NACK with ``code`` and ``detail``."""

    def __init__(self, code: NackCode, detail: int = 0) -> None:
        super().__init__(f"{code.name} ({detail})")
        self.code = code
        self.detail = detail


@dataclass(frozen=True)
class StoredTable:
    """An activated table: its image, CRC-32 and parsed form."""

    image: bytes
    crc: int
    table: DeviceImage


@dataclass
class TableStore:
    """The three slots and the transfer state.

    Attributes
    ----------
    active, previous : StoredTable or None
    activations : list of bytes
        Every image ever swapped in, in order (for tests; the firmware has no such list).
    """

    active: StoredTable | None = None
    previous: StoredTable | None = None
    state: StagingState = StagingState.EMPTY
    transfer_id: int = 0
    n_rows: int = 0
    total_bytes: int = 0
    declared_crc: int = 0
    received: int = 0
    staging: bytearray = field(default_factory=bytearray)
    last_activated_transfer: int = 0
    activations: list[bytes] = field(default_factory=list)
    #: table layouts this firmware runs (an old firmware: schema 1 only, so it refuses a compensated image)
    schemas: tuple[int, ...] = SUPPORTED_SCHEMA_IDS

    def begin(self, transfer_id: int, n_rows: int, total_bytes: int, image_crc: int) -> int:
        if not 1 <= n_rows <= MAX_ROWS or image_schema(n_rows, total_bytes) not in self.schemas:
            raise StoreRefusal(NackCode.TOO_LARGE, MAX_ROWS)
        self.state = StagingState.RECEIVING
        self.transfer_id, self.n_rows, self.total_bytes = transfer_id, n_rows, total_bytes
        self.declared_crc, self.received = image_crc, 0
        self.staging = bytearray(total_bytes)
        return 0

    def _check_transfer(self, transfer_id: int) -> None:
        if self.state == StagingState.EMPTY:
            raise StoreRefusal(NackCode.NO_TRANSFER)
        if transfer_id != self.transfer_id:
            raise StoreRefusal(NackCode.WRONG_TRANSFER, self.transfer_id)

    def write(self, transfer_id: int, offset: int, data: bytes) -> int:
        self._check_transfer(transfer_id)
        if offset > self.received:
            raise StoreRefusal(NackCode.OUT_OF_ORDER, self.received)
        if offset + len(data) > self.total_bytes:
            raise StoreRefusal(NackCode.TOO_LARGE, self.total_bytes)
        self.staging[offset : offset + len(data)] = data
        self.received = max(self.received, offset + len(data))
        self.state = StagingState.COMPLETE if self.received == self.total_bytes else StagingState.RECEIVING
        return self.received

    def verify(self, transfer_id: int) -> tuple[int, int, bool]:
        """Return (bytes held, CRC-32 of them, verified)."""
        self._check_transfer(transfer_id)
        held = bytes(self.staging[: self.received])
        computed = crc32(held)
        whole = self.received == self.total_bytes and computed == self.declared_crc
        if whole and validate_image(held) is None:
            self.state = StagingState.VERIFIED
        return self.received, computed, self.state == StagingState.VERIFIED

    def activate(self, transfer_id: int, image_crc: int) -> int:
        if (
            self.state == StagingState.EMPTY
            and transfer_id == self.last_activated_transfer
            and self.active is not None
            and self.active.crc == image_crc
        ):
            return image_crc  # a repeated ACTIVATE of what is already active: harmless
        self._check_transfer(transfer_id)
        if self.state != StagingState.VERIFIED:
            raise StoreRefusal(NackCode.NOT_VERIFIED, int(self.state))
        if image_crc != self.declared_crc:
            raise StoreRefusal(NackCode.CRC_MISMATCH, self.declared_crc)
        image = bytes(self.staging)
        new = StoredTable(image, self.declared_crc, DeviceImage.from_image(image))
        self.previous, self.active = self.active, new  # the atomic swap
        self.activations.append(image)
        self.last_activated_transfer = transfer_id
        self.clear_staging()
        return new.crc

    def rollback(self) -> int:
        if self.previous is None:
            raise StoreRefusal(NackCode.NO_PREVIOUS)
        self.active, self.previous = self.previous, self.active
        self.activations.append(self.active.image)
        return self.active.crc

    def clear_staging(self) -> None:
        self.state = StagingState.EMPTY
        self.staging = bytearray()
        self.received = 0
