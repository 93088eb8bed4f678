// Frame layer (PROTOCOL.md section 2): wire = COBS(packet) 0x00,
// packet = major:u8 type:u8 seq:u16le body crc32:u32le, CRC over everything before it.
#pragma once
#include <stddef.h>
#include <stdint.h>

#include "cobs.h"

namespace refbike {

constexpr uint8_t kProtocolMajor = 1;
constexpr size_t kHeaderSize = 4;
constexpr size_t kCrcSize = 4;
constexpr size_t kMaxBody = 250;
constexpr size_t kMaxPacket = kHeaderSize + kMaxBody + kCrcSize;
constexpr size_t kMaxEncoded = kMaxPacket + (kMaxPacket + 253) / 254;
constexpr size_t kMaxWire = kMaxEncoded + 1;  // with the delimiter

struct Frame {
  uint8_t type;
  uint16_t seq;
  const uint8_t* body;  // valid until the next FrameDecoder::feed()
  size_t body_length;
};

// Streaming decoder: call feed() with every received byte (from the UART ISR or loop()).
class FrameDecoder {
 public:
  enum class Result : uint8_t { kNone, kFrame, kCrcError, kFramingError, kOverflow, kBadMajor };

  Result feed(uint8_t byte);
  const Frame& frame() const { return frame_; }
  void reset() { length_ = 0; overflowed_ = false; }

  uint32_t crc_errors = 0;
  uint32_t framing_errors = 0;

 private:
  uint8_t encoded_[kMaxEncoded];
  uint8_t packet_[kMaxPacket];
  size_t length_ = 0;
  bool overflowed_ = false;
  Frame frame_{};
};

// Write a whole frame (delimiter included) into `out`; returns its length, 0 if it does not fit
// or `body_length` exceeds kMaxBody.
size_t encode_frame(uint8_t type, uint16_t seq, const uint8_t* body, size_t body_length,
                    uint8_t* out, size_t capacity);

}  // namespace refbike
