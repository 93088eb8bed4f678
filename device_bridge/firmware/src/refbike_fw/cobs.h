// Consistent Overhead Byte Stuffing, as device_bridge/framing.py (no delimiter included).
#pragma once
#include <stddef.h>
#include <stdint.h>

namespace refbike {

// Worst-case encoded size of `length` bytes.
constexpr size_t cobs_max_encoded(size_t length) { return length + length / 254 + 1; }

// Encode `length` bytes into `out` (capacity `capacity`); returns bytes written, 0 if too small.
size_t cobs_encode(const uint8_t* data, size_t length, uint8_t* out, size_t capacity);

// Decode; returns bytes written, or -1 for invalid COBS (a zero byte, a code past the end) or
// an `out` too small.
int32_t cobs_decode(const uint8_t* encoded, size_t length, uint8_t* out, size_t capacity);

}  // namespace refbike
