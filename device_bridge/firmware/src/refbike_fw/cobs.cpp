#include "cobs.h"

namespace refbike {

size_t cobs_encode(const uint8_t* data, size_t length, uint8_t* out, size_t capacity) {
  if (capacity < cobs_max_encoded(length)) return 0;
  size_t code_at = 0, written = 1;
  uint8_t code = 1;
  for (size_t i = 0; i < length; ++i) {
    if (data[i] == 0) {
      out[code_at] = code;
      code_at = written++;
      code = 1;
    } else {
      out[written++] = data[i];
      if (++code == 0xFF) {
        out[code_at] = code;
        code_at = written++;
        code = 1;
      }
    }
  }
  out[code_at] = code;
  return written;
}

int32_t cobs_decode(const uint8_t* encoded, size_t length, uint8_t* out, size_t capacity) {
  size_t index = 0, written = 0;
  while (index < length) {
    const uint8_t code = encoded[index];
    if (code == 0 || index + code > length) return -1;
    for (size_t k = index + 1; k < index + code; ++k) {
      if (encoded[k] == 0 || written >= capacity) return -1;
      out[written++] = encoded[k];
    }
    index += code;
    if (code != 0xFF && index < length) {
      if (written >= capacity) return -1;
      out[written++] = 0;
    }
  }
  return static_cast<int32_t>(written);
}

}  // namespace refbike
