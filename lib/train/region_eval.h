// A fixed set of frames for the per-region reconstruction error of a run (analysis/region_error.h):
// one episode's first steps with uniform random actions in the run's env, each frame with its
// noiseless twin. Made from a seed alone, so a resumed run rebuilds the same set and the metric is
// comparable across test rounds and across runs of the same env.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "analysis/region_error.h"
#include "train/config.h"

namespace dn::train {

struct RegionSet {
  int64_t steps = 0;
  std::vector<uint8_t> frames, clean;  // [steps, H, W, 3]
  std::vector<float> actions;          // [steps, A], row t = a_{t-1} (row 0 zero)
  std::vector<uint8_t> foreground;     // [steps, H, W]: analysis::foreground_mask(frames, clean)
};

// Whether the run's env has a video background and no camera jitter: then the pixels equal to the
// noiseless twin are the agent and the scene.
bool has_region_eval(const RunSettings& settings);

// The seed of a run's region set and of its posterior samples: from test.seed (RunStream::RegionEval).
uint64_t region_eval_seed(const RunSettings& settings);

// `steps` agent steps (at most one episode) of env.id from env seed `seed`.
RegionSet collect_region_set(const RunSettings& settings, uint64_t seed, int64_t steps);

// The errors on the set's frames; with `on_clean`, on its noiseless twins (the same regions): how a
// model trained on the noiseless env sees the same agent, the control for a video-background model.
analysis::RegionErrors region_errors(const model::WorldModelFamily& model, const RegionSet& set, uint64_t seed,
                                     bool on_clean = false);

}  // namespace dn::train
