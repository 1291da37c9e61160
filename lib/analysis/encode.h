// Posterior encoding of observation sequences and decoding of chosen latent features (algorithm.md §6):
// the denoised representation for embedders, probes and the signal/noise visualisation, for any
// world-model family through its feature groups (group 0 the signal).
#pragma once

#include <cstdint>
#include <vector>

#include "model/family.h"

namespace dn::analysis {

// Posterior features of every step of a sequence: rows of all groups, [steps, width].
struct Encoding {
  int64_t steps = 0;
  std::vector<model::FeatureGroup> groups;
  std::vector<float> features;
  int64_t width() const;
  // Group g's columns, [steps, groups[g].size] (empty if the family has no group g).
  std::vector<float> group(size_t g) const;
};

// Filter `steps` frames (uint8 HWC, the model's image size) through the posterior from the state of an
// episode start, as an acting agent does. actions is [steps, action_dim] with row t = a_{t-1}, the
// action that led to frame t (row 0 is ignored: the filter starts from a zero action). The features are
// the posterior samples drawn from `seed`, or the posterior means when posterior_mean is set (the
// recurrence always continues from the sample). Only reads the model: thread-safe for one model.
Encoding encode_sequence(const model::WorldModelFamily& model, const uint8_t* frames, const float* actions, int64_t steps,
                         uint64_t seed, bool posterior_mean);

// Decode `count` feature rows of all groups ([count, model.feature_size()]) into uint8 HWC images of the
// model's size: the decoder mean, + 0.5, x 255, rounded and clamped.
void decode_features(const model::WorldModelFamily& model, const float* features, int64_t count, uint8_t* images);

}  // namespace dn::analysis
