// Gains by measured speed: linear interpolation between rows, clamped at the ends, and the
// fork torque T_fork = F(v) . x + G(v)[1] * T_hand, x = [phi, delta, phidot, deltadot].
#pragma once
#include "table_store.h"

namespace refbike {

struct Gains {
  float F[4];  // N m/rad (angles), N m s/rad (rates)
  float G[2];  // on [T_phi, T_hand]
};

Gains gains_at(const GainSlot& table, float measured_speed);
float fork_torque(const GainSlot& table, float measured_speed, const float state[4], float hand_torque);

// The firmware law of contract section 5 in double precision (the table's float32 values
// promoted): measured = [phi, delta, phidot, deltadot] with deltadot the backward difference of
// delta; the compensation block of a schema-2 table inverts the sensors, the speed sensor and the
// motor and adds c deltadot_c + tau tanh(deltadot_c / width); clipped to +/- motor_limit (N m).
// A schema-1 table gives F(v) . x + G(v)[1] T_hand.
double compensated_command(const GainSlot& table, double measured_speed, const double measured[4], double hand_torque,
                           double motor_limit);

}  // namespace refbike
