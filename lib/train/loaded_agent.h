// A trained agent loaded from a run directory or checkpoint, for acting and for encoding observations.
#pragma once

#include <memory>
#include <string>

#include "envs/environment.h"
#include "train/config.h"
#include "train/trainer.h"

namespace dn::train {

struct LoadedAgent {
  Config config;
  RunSettings settings;  // config's run-level sections
  envs::EnvInfo env_info{};
  std::unique_ptr<Networks> nets;
  int64_t env_steps = 0;
  std::string checkpoint_dir;

  // Throws DN_ENOTFOUND, DN_EFORMAT, DN_EVERSION.
  static std::unique_ptr<LoadedAgent> load(const std::string& run_or_checkpoint);
};

}  // namespace dn::train
