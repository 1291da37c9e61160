// Latent sizes and states of the Denoised MDP world model (algorithm.md §1.1). Each part p in {x, y, z}
// has a GRU belief h^p and a stochastic state s^p; a part of width 0 is disabled (Dreamer: only x).
#pragma once

#include <cstdint>

#include "nn/ops.h"

namespace dn::model {

struct LatentSizes {
  int64_t x_belief = 120, x_state = 20;
  int64_t y_belief = 120, y_state = 20;
  int64_t z_belief = 0, z_state = 0;
  bool z_prior_uses_y = true;

  bool has_y() const { return y_state > 0; }
  bool has_z() const { return z_state > 0; }
  int64_t x_feature() const { return x_belief + x_state; }
  int64_t y_feature() const { return y_belief + y_state; }
  int64_t z_feature() const { return z_belief + z_state; }
  int64_t full_feature() const { return x_feature() + y_feature() + z_feature(); }
};

// One time step of the latent state for a batch: [B, width] each; disabled parts are invalid Vars.
struct LatentState {
  nn::Var hx, sx, hy, sy, hz, sz;
};

// A diagonal Gaussian's parameters, [B, width] each.
struct Gaussian {
  nn::Var mean, std;
};

}  // namespace dn::model
