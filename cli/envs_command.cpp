// denoise envs: list the registered environment ids.
#include <cstdio>

#include "cli/commands.h"
#include "cli/common.h"

namespace dn::cli {

void add_envs_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("envs", "List environment ids with action dimension and image size");
  cmd->callback([] {
    std::printf("%-48s %6s %9s\n", "id", "action", "image");
    for (size_t i = 0; i < dn_env_count(); ++i) {
      const char* id = dn_env_id(i);
      Env env(id, 0);
      const auto& info = env.info();
      char image[32];
      std::snprintf(image, sizeof image, "%dx%dx%d", info.obs_height, info.obs_width, info.obs_channels);
      std::printf("%-48s %6d %9s\n", id, info.action_dim, image);
    }
  });
}

}  // namespace dn::cli
