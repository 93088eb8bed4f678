#include "protocol.h"

namespace refbike {

bool parse_stage_begin(const uint8_t* body, size_t length, StageBeginMsg* out) {
  if (length != 12) return false;
  *out = {read_u16le(body), read_u16le(body + 2), read_u32le(body + 4), read_u32le(body + 8)};
  return true;
}

bool parse_stage_chunk(const uint8_t* body, size_t length, StageChunkMsg* out) {
  if (length < 6 || length > 6 + kChunkDataMax) return false;
  *out = {read_u16le(body), read_u32le(body + 2), body + 6, length - 6};
  return true;
}

bool parse_verify(const uint8_t* body, size_t length, VerifyMsg* out) {
  if (length != 2) return false;
  out->transfer_id = read_u16le(body);
  return true;
}

bool parse_activate(const uint8_t* body, size_t length, ActivateMsg* out) {
  if (length != 6) return false;
  *out = {read_u16le(body), read_u32le(body + 2)};
  return true;
}

}  // namespace refbike
