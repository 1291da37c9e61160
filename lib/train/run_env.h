// The env a run trains, tests and acts in: env.id with the run's env.* settings (its action repeat).
// Training episodes may be cut shorter (train.episode_length); test episodes always run the env's
// whole time limit, so returns stay comparable with the paper's.
#pragma once

#include <cstdint>
#include <memory>

#include "envs/registry.h"
#include "train/config.h"

namespace dn::train {

enum class EpisodeUse { Test, Train };

inline std::unique_ptr<envs::Environment> make_run_env(const RunSettings& settings, uint64_t seed,
                                                       EpisodeUse use = EpisodeUse::Test) {
  envs::EnvParams params;
  params.action_repeat = settings.env.action_repeat;
  params.image_size = settings.env.image_size;
  if (use == EpisodeUse::Train) params.max_control_steps = static_cast<int>(settings.train.episode_length);
  return envs::make_env(settings.env.id, seed, params);
}

}  // namespace dn::train
