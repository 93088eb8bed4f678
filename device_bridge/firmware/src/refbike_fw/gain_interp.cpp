#include "gain_interp.h"

namespace refbike {

Gains gains_at(const GainSlot& table, float v) {
  Gains out{};
  const size_t n = table.n_rows;
  size_t lo = 0;
  float t = 0.0f;
  if (n > 1 && v > table.value(0, 0)) {
    if (v >= table.value(n - 1, 0)) {
      lo = n - 1;
    } else {
      size_t hi = n - 1;  // invariant: speed[lo] < v < speed[hi]... or equal at lo
      while (hi - lo > 1) {
        const size_t mid = (lo + hi) / 2;
        if (table.value(mid, 0) <= v) lo = mid; else hi = mid;
      }
      const float v0 = table.value(lo, 0), v1 = table.value(lo + 1, 0);
      t = (v - v0) / (v1 - v0);
    }
  }
  for (size_t k = 0; k < 6; ++k) {
    const float a = table.value(lo, 1 + k);
    const float value = t > 0.0f ? a + t * (table.value(lo + 1, 1 + k) - a) : a;
    if (k < 4) out.F[k] = value; else out.G[k - 4] = value;
  }
  return out;
}

float fork_torque(const GainSlot& table, float measured_speed, const float state[4], float hand_torque) {
  const Gains g = gains_at(table, measured_speed);
  float torque = g.G[1] * hand_torque;
  for (int k = 0; k < 4; ++k) torque += g.F[k] * state[k];
  return torque;
}

}  // namespace refbike
