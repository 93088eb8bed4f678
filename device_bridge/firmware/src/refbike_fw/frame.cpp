#include "frame.h"

#include <string.h>

#include "crc32.h"

namespace refbike {

static inline uint32_t read_u32le(const uint8_t* p) {
  return uint32_t(p[0]) | uint32_t(p[1]) << 8 | uint32_t(p[2]) << 16 | uint32_t(p[3]) << 24;
}

FrameDecoder::Result FrameDecoder::feed(uint8_t byte) {
  if (byte != 0) {
    if (overflowed_) return Result::kNone;
    if (length_ >= kMaxEncoded) {  // drop everything up to the next delimiter
      overflowed_ = true;
      length_ = 0;
      return Result::kNone;
    }
    encoded_[length_++] = byte;
    return Result::kNone;
  }
  if (overflowed_) {
    overflowed_ = false;
    ++framing_errors;
    return Result::kOverflow;
  }
  const size_t encoded_length = length_;
  length_ = 0;
  if (encoded_length == 0) return Result::kNone;  // back-to-back delimiters resynchronise
  const int32_t n = cobs_decode(encoded_, encoded_length, packet_, kMaxPacket);
  if (n < int32_t(kHeaderSize + kCrcSize)) {
    ++framing_errors;
    return Result::kFramingError;
  }
  const size_t packet_length = size_t(n);
  if (crc32(packet_, packet_length - kCrcSize) != read_u32le(packet_ + packet_length - kCrcSize)) {
    ++crc_errors;
    return Result::kCrcError;
  }
  if (packet_[0] != kProtocolMajor) {
    ++framing_errors;
    return Result::kBadMajor;
  }
  frame_.type = packet_[1];
  frame_.seq = uint16_t(packet_[2] | packet_[3] << 8);
  frame_.body = packet_ + kHeaderSize;
  frame_.body_length = packet_length - kHeaderSize - kCrcSize;
  return Result::kFrame;
}

size_t encode_frame(uint8_t type, uint16_t seq, const uint8_t* body, size_t body_length,
                    uint8_t* out, size_t capacity) {
  if (body_length > kMaxBody) return 0;
  uint8_t packet[kMaxPacket];
  packet[0] = kProtocolMajor;
  packet[1] = type;
  packet[2] = uint8_t(seq);
  packet[3] = uint8_t(seq >> 8);
  if (body_length) memcpy(packet + kHeaderSize, body, body_length);
  const size_t length = kHeaderSize + body_length;
  const uint32_t crc = crc32(packet, length);
  for (int k = 0; k < 4; ++k) packet[length + k] = uint8_t(crc >> (8 * k));
  const size_t encoded = cobs_encode(packet, length + kCrcSize, out, capacity);
  if (encoded == 0 || encoded + 1 > capacity) return 0;
  out[encoded] = 0;
  return encoded + 1;
}

}  // namespace refbike
