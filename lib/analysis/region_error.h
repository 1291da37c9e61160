// Reconstruction error by image region: the agent and scene pixels against the background pixels of
// a distractor env (the issue-19 diagnosis). A world model that ignores the small agent in front of a
// video still has a low total pixel error; the foreground error shows it. For a model with a noise
// latent, the signal decode Dec(x_t, y_0, z_0) on the foreground says whether x holds the agent, and
// the noise decode Dec(x_0, y_t, z_t) on the background whether y holds the video.
#pragma once

#include <cstdint>
#include <optional>
#include <utility>
#include <vector>

#include "model/family.h"

namespace dn::analysis {

struct RegionErrors {
  // Mean squared error per channel element, on the model's [-0.5, 0.5] scale (as train/mse/obs).
  double foreground = 0, background = 0;
  // Only for families with noise groups (nullopt for Dreamer).
  std::optional<double> signal_foreground, noise_background;
  double foreground_fraction = 0;  // of all pixels
};

// The decodes of a filtered sequence (uint8 HWC, as decode_features writes them): the reconstruction
// Dec(x_t, y_t, z_t), and for a family with noise groups its "signal" and "noise" decode views
// (Denoised MDP: Dec(x_t, y_0, z_0), noise held at step 0, and Dec(x_0, y_t, z_t); TIA: its task and
// distractor streams; empty otherwise), with the posterior of encode_sequence(..., seed, false).
struct SequenceDecodes {
  std::vector<uint8_t> full, signal, noise;
};
SequenceDecodes decode_sequence(const model::WorldModelFamily& model, const uint8_t* frames, const float* actions,
                                int64_t steps, uint64_t seed);

// 1 where an observation pixel equals its noiseless twin `clean` (all three channels): the distractors
// left it alone, so it shows the agent or the scene. `pixels` = frames x height x width.
std::vector<uint8_t> foreground_mask(const uint8_t* frames, const uint8_t* clean, int64_t pixels);

// Mean squared error per channel element (on the [0, 1] scale, as RegionErrors) of uint8 HWC `images`
// against `frames` over the foreground pixels and over the background ones: {foreground, background}.
// `pixels` = frames x height x width. Throws DN_EINVAL if one of the regions is empty.
std::pair<double, double> region_mse(const uint8_t* images, const uint8_t* frames, const uint8_t* foreground, int64_t pixels);

// decode_sequence of `steps` frames (actions [steps, A] with row t = a_{t-1}), each pixel scored against
// the frame by the region `foreground` (one byte per pixel, as foreground_mask) gives it. Throws DN_EINVAL if no pixel is
// foreground or none background.
RegionErrors region_errors(const model::WorldModelFamily& model, const uint8_t* frames, const uint8_t* foreground,
                           const float* actions, int64_t steps, uint64_t seed);

}  // namespace dn::analysis
