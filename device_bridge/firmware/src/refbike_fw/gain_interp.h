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

}  // namespace refbike
