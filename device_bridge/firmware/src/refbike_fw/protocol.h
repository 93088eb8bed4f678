// Message types and the staging-message layouts of PROTOCOL.md section 4 (little-endian).
#pragma once
#include <stddef.h>
#include <stdint.h>

namespace refbike {

constexpr uint8_t kProtocolVersion = 1;
constexpr uint16_t kTableSchemaId = 1;        // rows of 7 float32: speed, f1..f4, g1, g2
constexpr uint16_t kCompensatedSchemaId = 2;  // those rows, then the 8-float compensation block
constexpr size_t kChunkDataMax = 240;

enum MessageType : uint8_t {
  kHello = 0x01, kStatus = 0x02, kStageBegin = 0x03, kStageChunk = 0x04, kVerify = 0x05,
  kActivate = 0x06, kRollback = 0x07, kSetController = 0x08, kTelemetryControl = 0x09,
  kPerturb = 0x0A, kAck = 0x80, kHelloReply = 0x81, kStatusReply = 0x82, kStageAck = 0x84,
  kVerifyReply = 0x85, kNack = 0x8F, kTelemetry = 0xC0, kBootNotice = 0xC1,
};

enum NackCode : uint8_t {
  kOk = 0, kBadMessage = 1, kSchemaMismatch = 2, kNoTransfer = 3, kWrongTransfer = 4,
  kOutOfOrder = 5, kTooLarge = 6, kIncomplete = 7, kCrcMismatch = 8, kInvalidTable = 9,
  kNotVerified = 10, kNoPrevious = 11, kUnsupported = 12,
};

struct StageBeginMsg { uint16_t transfer_id; uint16_t n_rows; uint32_t total_bytes; uint32_t image_crc; };
struct StageChunkMsg { uint16_t transfer_id; uint32_t offset; const uint8_t* data; size_t length; };
struct VerifyMsg { uint16_t transfer_id; };
struct ActivateMsg { uint16_t transfer_id; uint32_t image_crc; };

// Each returns false if the body length does not match the layout.
bool parse_stage_begin(const uint8_t* body, size_t length, StageBeginMsg* out);
bool parse_stage_chunk(const uint8_t* body, size_t length, StageChunkMsg* out);
bool parse_verify(const uint8_t* body, size_t length, VerifyMsg* out);
bool parse_activate(const uint8_t* body, size_t length, ActivateMsg* out);

inline uint16_t read_u16le(const uint8_t* p) { return uint16_t(p[0] | p[1] << 8); }
inline uint32_t read_u32le(const uint8_t* p) {
  return uint32_t(p[0]) | uint32_t(p[1]) << 8 | uint32_t(p[2]) << 16 | uint32_t(p[3]) << 24;
}
inline void write_u16le(uint8_t* p, uint16_t v) { p[0] = uint8_t(v); p[1] = uint8_t(v >> 8); }
inline void write_u32le(uint8_t* p, uint32_t v) {
  for (int k = 0; k < 4; ++k) p[k] = uint8_t(v >> (8 * k));
}

}  // namespace refbike
