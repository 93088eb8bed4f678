#include "table_store.h"

#include <math.h>
#include <string.h>

#include "crc32.h"

namespace refbike {

float GainSlot::value(size_t row, size_t column) const {
  float v;
  memcpy(&v, image + row * kRowBytes + 4 * column, sizeof v);  // little-endian on ARM and x86
  return v;
}

float GainSlot::compensation(size_t k) const {
  float v;
  memcpy(&v, image + n_rows * kRowBytes + 4 * k, sizeof v);
  return v;
}

// Accepted range of each compensation entry (device_bridge/table.py COMPENSATION_BOUNDS).
static const float kCompensationBounds[kCompensationFloats][2] = {
    {0.2f, 5.0f}, {0.2f, 5.0f}, {0.5f, 2.0f}, {-2.0f, 2.0f}, {0.1f, 3.0f}, {-2.0f, 5.0f}, {0.0f, 2.0f}, {1e-3f, 10.0f}};

bool validate_table_image(const uint8_t* image, size_t n_rows, bool compensated) {
  if (n_rows < 1 || n_rows > kMaxRows) return false;
  if (compensated) {
    for (size_t k = 0; k < kCompensationFloats; ++k) {
      float v;
      memcpy(&v, image + n_rows * kRowBytes + 4 * k, sizeof v);
      if (!isfinite(v) || v < kCompensationBounds[k][0] || v > kCompensationBounds[k][1]) return false;
    }
  }
  float previous_speed = 0.0f;
  for (size_t row = 0; row < n_rows; ++row) {
    for (size_t column = 0; column < kRowFloats; ++column) {
      float v;
      memcpy(&v, image + row * kRowBytes + 4 * column, sizeof v);
      if (!isfinite(v)) return false;
      if (column == 0) {
        if (row > 0 && !(v > previous_speed)) return false;
        previous_speed = v;
      }
    }
  }
  return true;
}

TableStore::TableStore()
    : active_(kNone), previous_(kNone), staging_(0), state_(StagingState::kEmpty), transfer_id_(0),
      n_rows_(0), total_bytes_(0), declared_crc_(0), received_(0), last_activated_transfer_(0) {
  for (auto& slot : slots_) { slot.n_rows = 0; slot.crc = 0; slot.compensated = false; }
}

const GainSlot* TableStore::active() const {
  const uint8_t index = active_;
  return index == kNone ? nullptr : &slots_[index];
}

const GainSlot* TableStore::previous() const {
  return previous_ == kNone ? nullptr : &slots_[previous_];
}

NackCode TableStore::begin(uint16_t transfer_id, uint16_t n_rows, uint32_t total_bytes, uint32_t image_crc) {
  const uint32_t rows_bytes = uint32_t(n_rows) * kRowBytes;
  if (n_rows < 1 || n_rows > kMaxRows || (total_bytes != rows_bytes && total_bytes != rows_bytes + kCompensationBytes)) {
    return kTooLarge;
  }
  state_ = StagingState::kReceiving;
  transfer_id_ = transfer_id;
  n_rows_ = n_rows;
  total_bytes_ = total_bytes;
  declared_crc_ = image_crc;
  received_ = 0;
  return kOk;
}

NackCode TableStore::check_transfer(uint16_t transfer_id) const {
  if (state_ == StagingState::kEmpty) return kNoTransfer;
  if (transfer_id != transfer_id_) return kWrongTransfer;
  return kOk;
}

NackCode TableStore::write(uint16_t transfer_id, uint32_t offset, const uint8_t* data, size_t length, uint32_t* held) {
  const NackCode check = check_transfer(transfer_id);
  if (check != kOk) return check;
  if (offset > received_) { *held = received_; return kOutOfOrder; }
  if (offset + length > total_bytes_) return kTooLarge;
  memcpy(slots_[staging_].image + offset, data, length);
  if (offset + length > received_) received_ = uint32_t(offset + length);
  state_ = received_ == total_bytes_ ? StagingState::kComplete : StagingState::kReceiving;
  *held = received_;
  return kOk;
}

NackCode TableStore::verify(uint16_t transfer_id, uint32_t* held, uint32_t* computed_crc, bool* verified) {
  const NackCode check = check_transfer(transfer_id);
  if (check != kOk) return check;
  const GainSlot& slot = slots_[staging_];
  *held = received_;
  *computed_crc = crc32(slot.image, received_);
  const bool compensated = total_bytes_ != uint32_t(n_rows_) * kRowBytes;
  if (received_ == total_bytes_ && *computed_crc == declared_crc_ && validate_table_image(slot.image, n_rows_, compensated)) {
    state_ = StagingState::kVerified;
  }
  *verified = state_ == StagingState::kVerified;
  return kOk;
}

NackCode TableStore::activate(uint16_t transfer_id, uint32_t image_crc, uint32_t* active_crc) {
  const GainSlot* current = active();
  if (state_ == StagingState::kEmpty && transfer_id == last_activated_transfer_ && current != nullptr &&
      current->crc == image_crc) {
    *active_crc = image_crc;  // a repeated ACTIVATE of what already runs: harmless
    return kOk;
  }
  const NackCode check = check_transfer(transfer_id);
  if (check != kOk) return check;
  if (state_ != StagingState::kVerified) return kNotVerified;
  if (image_crc != declared_crc_) return kCrcMismatch;
  GainSlot& slot = slots_[staging_];
  slot.n_rows = n_rows_;
  slot.crc = declared_crc_;
  slot.compensated = total_bytes_ != uint32_t(n_rows_) * kRowBytes;
  const uint8_t old_active = active_;
  active_ = staging_;  // the atomic swap: a single byte store
  previous_ = old_active;
  for (uint8_t k = 0; k < 3; ++k) {  // stage next into the slot that is neither
    if (k != active_ && k != previous_) staging_ = k;
  }
  state_ = StagingState::kEmpty;
  received_ = 0;
  last_activated_transfer_ = transfer_id;
  *active_crc = slot.crc;
  return kOk;
}

NackCode TableStore::rollback(uint32_t* active_crc) {
  if (previous_ == kNone) return kNoPrevious;
  const uint8_t old_active = active_;
  active_ = previous_;
  previous_ = old_active;
  *active_crc = slots_[active_].crc;
  return kOk;
}

}  // namespace refbike
