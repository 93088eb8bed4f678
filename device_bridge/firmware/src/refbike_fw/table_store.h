// The gain-table store: three static slots (active, previous, staging), no allocation.
//
// Rules (identical to device_bridge/simbike/table_store.py): chunks arrive in order (resends of
// bytes already held are accepted); verify() marks the staging slot verified only when it is
// whole, its CRC-32 equals the one begin() announced and the rows are a valid table (finite,
// speeds strictly increasing); activate() swaps it in by one store to `active_`, so the control
// loop sees the old table or the new one, never a mix. The slot that stops being active becomes
// `previous` (rollback target) and is only overwritten two pushes later, long after any loop
// that was still reading it has finished.
#pragma once
#include <stddef.h>
#include <stdint.h>

#include "protocol.h"

namespace refbike {

constexpr size_t kRowFloats = 7;
constexpr size_t kRowBytes = 4 * kRowFloats;
constexpr size_t kMaxRows = 256;
// Schema 2 appends the compensation block (contract section 5) after the rows: 8 float32 in the
// order fork_encoder_scale, lean_rate_gyro_scale, speed_slope, speed_offset, motor_torque_gain,
// steer_viscous_friction, coulomb_tau, coulomb_width. The image length tells the layouts apart
// (n * 28 or n * 28 + 32 bytes).
constexpr size_t kCompensationFloats = 8;
constexpr size_t kCompensationBytes = 4 * kCompensationFloats;

struct GainSlot {
  uint8_t image[kMaxRows * kRowBytes + kCompensationBytes];  // rows of 7 little-endian float32 (+ block)
  uint16_t n_rows;
  uint32_t crc;
  bool compensated;                              // the image carries the compensation block
  float value(size_t row, size_t column) const;  // column 0 speed, 1..4 F, 5..6 G
  float compensation(size_t k) const;            // block entry k (only if compensated)
};

enum class StagingState : uint8_t { kEmpty = 0, kReceiving = 1, kComplete = 2, kVerified = 3 };

class TableStore {
 public:
  TableStore();

  NackCode begin(uint16_t transfer_id, uint16_t n_rows, uint32_t total_bytes, uint32_t image_crc);
  // On success *held is the number of contiguous bytes held; on kOutOfOrder, *held is the offset
  // expected next (the NACK detail).
  NackCode write(uint16_t transfer_id, uint32_t offset, const uint8_t* data, size_t length, uint32_t* held);
  NackCode verify(uint16_t transfer_id, uint32_t* held, uint32_t* computed_crc, bool* verified);
  NackCode activate(uint16_t transfer_id, uint32_t image_crc, uint32_t* active_crc);
  NackCode rollback(uint32_t* active_crc);

  // What the 100 Hz loop reads (read the pointer once per loop). nullptr: no table yet.
  const GainSlot* active() const;
  const GainSlot* previous() const;
  StagingState staging_state() const { return state_; }

 private:
  GainSlot slots_[3];
  volatile uint8_t active_;  // index into slots_, or kNone
  uint8_t previous_;
  uint8_t staging_;
  StagingState state_;
  uint16_t transfer_id_;
  uint16_t n_rows_;
  uint32_t total_bytes_;
  uint32_t declared_crc_;
  uint32_t received_;
  uint16_t last_activated_transfer_;
  static constexpr uint8_t kNone = 0xFF;
  NackCode check_transfer(uint16_t transfer_id) const;
};

// True if `image` holds `n_rows` rows of finite floats with strictly increasing speeds (and, when
// `compensated`, a compensation block whose entries are finite and within their bounds).
bool validate_table_image(const uint8_t* image, size_t n_rows, bool compensated = false);

}  // namespace refbike
