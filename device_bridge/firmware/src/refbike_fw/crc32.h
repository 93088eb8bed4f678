// CRC-32/ISO-HDLC (the zlib/binascii.crc32 CRC): reflected poly 0xEDB88320, init and xorout
// 0xFFFFFFFF. Incremental: crc32_update(crc32_update(0, a), b) == crc32(a + b).
#pragma once
#include <stddef.h>
#include <stdint.h>

namespace refbike {

uint32_t crc32_update(uint32_t crc, const uint8_t* data, size_t length);
inline uint32_t crc32(const uint8_t* data, size_t length) { return crc32_update(0, data, length); }

}  // namespace refbike
