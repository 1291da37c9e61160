// The env a run trains, tests and acts in: env.id with the run's env.* settings (its action repeat).
#pragma once

#include <cstdint>
#include <memory>

#include "envs/registry.h"
#include "train/config.h"

namespace dn::train {

inline std::unique_ptr<envs::Environment> make_run_env(const Config& config, uint64_t seed) {
  envs::EnvParams params;
  params.action_repeat = static_cast<int>(config.get_int("env.action_repeat"));
  return envs::make_env(config.get_string("env.id"), seed, params);
}

}  // namespace dn::train
