#include "gain_interp.h"

#include <math.h>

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

// F (4) and G (2) at v in double: linear between rows, held at the ends.
static void gains_at_double(const GainSlot& table, double v, double F[4], double G[2]) {
  const size_t n = table.n_rows;
  size_t lo = 0;
  double t = 0.0;
  if (n > 1 && v > double(table.value(0, 0))) {
    if (v >= double(table.value(n - 1, 0))) {
      lo = n - 1;
    } else {
      size_t hi = n - 1;
      while (hi - lo > 1) {
        const size_t mid = (lo + hi) / 2;
        if (double(table.value(mid, 0)) <= v) lo = mid; else hi = mid;
      }
      const double v0 = table.value(lo, 0), v1 = table.value(lo + 1, 0);
      t = (v - v0) / (v1 - v0);
    }
  }
  for (size_t k = 0; k < 6; ++k) {
    const double a = table.value(lo, 1 + k);
    const double value = t > 0.0 ? a + t * (double(table.value(lo + 1, 1 + k)) - a) : a;
    if (k < 4) F[k] = value; else G[k - 4] = value;
  }
}

double compensated_command(const GainSlot& table, double measured_speed, const double measured[4], double hand_torque,
                           double motor_limit) {
  double c[kCompensationFloats] = {1.0, 1.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.05};
  if (table.compensated) {
    for (size_t k = 0; k < kCompensationFloats; ++k) c[k] = table.compensation(k);
  }
  const double x[4] = {measured[0], measured[1] / c[0], measured[2] / c[1], measured[3] / c[0]};
  double F[4], G[2];
  gains_at_double(table, (measured_speed - c[3]) / c[2], F, G);
  double torque = F[0] * x[0] + F[1] * x[1] + F[2] * x[2] + F[3] * x[3] + G[1] * hand_torque + c[5] * x[3];
  if (c[6] != 0.0) torque += c[6] * tanh(x[3] / c[7]);
  torque /= c[4];
  if (torque > motor_limit) torque = motor_limit;
  if (torque < -motor_limit) torque = -motor_limit;
  return torque;
}

}  // namespace refbike
