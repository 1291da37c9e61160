// denoise rollout: run a fixed policy in an env and write videos, first frames and returns.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <vector>

#include "cli/commands.h"
#include "cli/common.h"
#include "cli/video.h"

namespace dn::cli {
namespace {

struct RolloutOptions {
  std::string env_id = "reacher_easy";
  std::string policy = "random";
  int episodes = 1;
  uint64_t seed = 0;
  std::string out;
  int scale = 4;
  bool no_video = false;
  int action_repeat = 0;  // 0: the env's own
};

void run_rollout(const RolloutOptions& o) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(o.out, ec);
  if (ec) throw CliError("cannot create output directory " + o.out + ": " + ec.message());
  std::ofstream returns(fs::path(o.out) / "returns.jsonl");
  if (!returns) throw CliError("cannot write " + (fs::path(o.out) / "returns.jsonl").string());

  for (int episode = 0; episode < o.episodes; ++episode) {
    // Episode i uses env seed (seed + i), so any single episode can be reproduced on its own.
    const uint64_t seed = o.seed + static_cast<uint64_t>(episode);
    Env env(o.env_id, seed, o.action_repeat);
    const auto& info = env.info();
    std::vector<uint8_t> obs(env.obs_size());
    std::vector<float> action(info.action_dim, 0.0f);
    UniformActions random_actions(seed);

    char name[64];
    std::snprintf(name, sizeof name, "episode-%03d", episode);
    const double fps = 1.0 / (info.control_timestep * info.action_repeat);
    std::unique_ptr<VideoFile> video;
    if (!o.no_video)
      video = std::make_unique<VideoFile>((fs::path(o.out) / (std::string(name) + ".mp4")).string(), info.obs_width,
                                          info.obs_height, fps, o.scale);
    // Without video the env skips rendering entirely (physics only).
    uint8_t* obs_ptr = video ? obs.data() : nullptr;
    const size_t obs_size = video ? obs.size() : 0;
    check(dn_env_reset(env.get(), obs_ptr, obs_size));
    if (video) {
      write_png((fs::path(o.out) / (std::string(name) + ".png")).string(), obs.data(), info.obs_width,
                info.obs_height, o.scale);
      video->write(obs.data());
    }

    double episode_return = 0.0;
    dn_step_result result = DN_STEP_RESULT_INIT;
    do {
      if (o.policy == "random") random_actions.fill(action);
      check(dn_env_step(env.get(), action.data(), action.size(), obs_ptr, obs_size, &result));
      episode_return += result.reward;
      if (video) video->write(obs.data());
    } while (!result.terminated && !result.truncated);

    returns << "{\"episode\": " << episode << ", \"seed\": " << seed << ", \"return\": " << episode_return
            << ", \"length\": " << result.episode_step << ", \"env\": \"" << json_escape(o.env_id)
            << "\", \"policy\": \"" << o.policy << "\"}\n";
    returns.flush();
    std::fprintf(stderr, "episode %d/%d (seed %llu): return %.1f over %d steps", episode + 1, o.episodes,
                 static_cast<unsigned long long>(seed), episode_return, result.episode_step);
    if (video)
      std::fprintf(stderr, " -> %s/%s.mp4 [%s]\n", o.out.c_str(), name, video->codec().c_str());
    else
      std::fprintf(stderr, " [no video]\n");
  }
  if (!returns) throw CliError("writing returns.jsonl failed");
}

}  // namespace

void add_rollout_command(CLI::App& app) {
  auto opts = std::make_shared<RolloutOptions>();
  auto* cmd = app.add_subcommand("rollout", "Run a fixed policy and write episode videos, PNGs and returns");
  cmd->add_option("--env", opts->env_id, "Environment id (see `denoise envs`)")->capture_default_str();
  cmd->add_option("--policy", opts->policy, "random (uniform in [-1,1]) or zero")
      ->check(CLI::IsMember({"random", "zero"}))
      ->capture_default_str();
  cmd->add_option("--episodes", opts->episodes, "Number of episodes")->check(CLI::Range(1, 100000))->capture_default_str();
  cmd->add_option("--seed", opts->seed, "Seed of episode 0; episode i uses seed + i")->capture_default_str();
  cmd->add_option("--out", opts->out, "Output directory (episode-NNN.mp4, episode-NNN.png, returns.jsonl)")->required();
  cmd->add_option("--scale", opts->scale, "Integer upscaling of video and PNG frames (1 = raw observation)")
      ->check(CLI::Range(1, 16))
      ->capture_default_str();
  cmd->add_option("--action-repeat", opts->action_repeat,
                  "Control steps per agent step, rewards summed (0: the env's own, 2 for every env here)")
      ->check(CLI::Range(0, 1000))
      ->capture_default_str();
  cmd->add_flag("--no-video", opts->no_video, "Write only returns.jsonl and skip rendering (physics only)");
  cmd->callback([opts] { run_rollout(*opts); });
}

}  // namespace dn::cli
