// Posterior encoding of observation sequences and decoding of chosen latent features (algorithm.md §6):
// the denoised representation for embedders, probes and the signal/noise visualisation.
#pragma once

#include <cstdint>
#include <vector>

#include "model/world_model.h"

namespace dn::analysis {

// Posterior features of every step of a sequence, row-major [steps, dim] per part (y, z empty when the
// model has no such part).
struct Encoding {
  int64_t steps = 0, x_dim = 0, y_dim = 0, z_dim = 0;
  std::vector<float> x, y, z;
};

// Filter `steps` frames (uint8 HWC, the model's image size) through the posterior from the zero state,
// as an acting agent does. actions is [steps, action_dim] with row t = a_{t-1}, the action that led to
// frame t (row 0 is ignored: the filter starts from a zero action). The features are [h, s] with s the
// posterior sample drawn from `seed`, or the posterior mean when posterior_mean is set (the recurrence
// always continues from the sample). Only reads the model: thread-safe for one model.
Encoding encode_sequence(const model::WorldModel& model, const uint8_t* frames, const float* actions, int64_t steps,
                         uint64_t seed, bool posterior_mean);

// Decode `count` feature rows (x [count, x_dim], y and z likewise, NULL when the part is empty) into
// uint8 HWC images of the model's size: the decoder mean, + 0.5, x 255, rounded and clamped.
void decode_features(const model::WorldModel& model, const float* x, const float* y, const float* z, int64_t count,
                     uint8_t* images);

}  // namespace dn::analysis
