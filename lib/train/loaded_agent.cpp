#include "train/loaded_agent.h"

#include "train/checkpoint.h"
#include "train/run_env.h"

namespace dn::train {

std::unique_ptr<LoadedAgent> LoadedAgent::load(const std::string& path) {
  auto a = std::make_unique<LoadedAgent>();
  a->checkpoint_dir = resolve_checkpoint(path);
  a->config = read_checkpoint_config(a->checkpoint_dir);
  a->config.validate();
  a->settings = run_settings(a->config);
  // The env gives the action and image sizes the networks were built for.
  a->env_info = make_run_env(a->settings, 0)->info();
  a->nets = std::make_unique<Networks>(a->config, a->env_info.action_dim, a->env_info.obs_height, a->env_info.state_dim);
  read_checkpoint_weights(a->checkpoint_dir, *a->nets);
  a->env_steps = read_checkpoint_env_steps(a->checkpoint_dir);
  return a;
}

}  // namespace dn::train
