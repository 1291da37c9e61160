// denoise eval: play test episodes with a trained agent (its run's test policy, or --policy) and report the returns.
#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <vector>

#include "cli/commands.h"
#include "cli/common.h"
#include "cli/video.h"

namespace dn::cli {
namespace {

struct EvalOptions {
  std::string run;
  int episodes = 10;
  uint64_t seed = 1841;
  bool json = false;
  std::string video_dir;
  std::string env_id;
  std::string policy;  // empty: the run's test.policy
  int threads = 2;
  bool random_baseline = true;
};

struct ReturnStats {
  double mean = 0, stddev = 0;
};

ReturnStats stats_of(const std::vector<double>& returns) {
  ReturnStats s;
  for (double r : returns) s.mean += r / returns.size();
  double var = 0;
  for (double r : returns) var += (r - s.mean) * (r - s.mean) / returns.size();
  s.stddev = std::sqrt(var);
  return s;
}

int32_t act_mode(const std::string& policy) {
  if (policy.empty()) return -1;  // the run's test mode
  if (policy == "mean") return DN_ACT_MEAN;
  if (policy == "sample") return DN_ACT_SAMPLE;
  return DN_ACT_MODE;  // "sample_mode" (CLI11 checks the choices)
}

// --video: one MP4 per episode, opened at its first frame (the callback runs on the library's workers).
struct VideoSink {
  std::string dir;
  int width = 0, height = 0;
  double fps = 0;
  std::mutex mutex;
  std::map<int32_t, std::unique_ptr<VideoFile>> files;
  std::exception_ptr failure;

  static void on_frame(void* user, int32_t episode, const uint8_t* frame, size_t) {
    auto* sink = static_cast<VideoSink*>(user);
    VideoFile* file = nullptr;
    {
      const std::lock_guard lock(sink->mutex);
      if (sink->failure) return;
      try {
        auto& slot = sink->files[episode];
        if (!slot) {
          char name[64];
          std::snprintf(name, sizeof name, "eval-%03d.mp4", episode);
          slot = std::make_unique<VideoFile>((std::filesystem::path(sink->dir) / name).string(), sink->width, sink->height,
                                             sink->fps, 4);
        }
        file = slot.get();
      } catch (...) {
        sink->failure = std::current_exception();  // no exception may cross the C callback
        return;
      }
    }
    try {
      file->write(frame);  // one episode's frames come from one worker, in order
    } catch (...) {
      const std::lock_guard lock(sink->mutex);
      if (!sink->failure) sink->failure = std::current_exception();
    }
  }
};

void run_eval(const EvalOptions& o) {
  dn_agent* agent = nullptr;
  check(dn_agent_load(&agent, o.run.c_str()));
  std::unique_ptr<dn_agent, void (*)(dn_agent*)> owner(agent, dn_agent_destroy);
  dn_agent_info ainfo = DN_AGENT_INFO_INIT;
  check(dn_agent_get_info(agent, &ainfo));
  const std::string env_id = o.env_id.empty() ? dn_agent_env_id(agent) : o.env_id;
  dn_eval_params params;
  dn_eval_params_init(&params);
  params.episodes = o.episodes;
  params.seed = o.seed;
  params.mode = act_mode(o.policy);
  params.threads = o.threads;
  params.random_baseline = o.random_baseline ? 1 : 0;
  params.env_id = o.env_id.empty() ? nullptr : o.env_id.c_str();
  VideoSink video;
  if (!o.video_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(o.video_dir, ec);
    if (ec) throw CliError("cannot create " + o.video_dir + ": " + ec.message());
    Env probe(env_id, 0, ainfo.action_repeat, ainfo.obs_height);
    video.dir = o.video_dir;
    video.width = probe.info().obs_width;
    video.height = probe.info().obs_height;
    video.fps = 1.0 / (probe.info().control_timestep * probe.info().action_repeat);
    params.on_frame = VideoSink::on_frame;
    params.user = &video;
  }
  std::vector<double> returns(static_cast<size_t>(o.episodes)), random_returns(static_cast<size_t>(o.episodes));
  check(dn_agent_evaluate(agent, &params, returns.data(), returns.size(), random_returns.data(), random_returns.size()));
  video.files.clear();  // closes the videos
  if (video.failure) std::rethrow_exception(video.failure);
  if (!o.json)
    for (int e = 0; e < o.episodes; ++e) {
      std::fprintf(stderr, "episode %d/%d: return %.1f", e + 1, o.episodes, returns[static_cast<size_t>(e)]);
      if (o.random_baseline) std::fprintf(stderr, " (random policy %.1f)", random_returns[static_cast<size_t>(e)]);
      std::fprintf(stderr, "\n");
    }

  const ReturnStats agent_stats = stats_of(returns), random_stats = stats_of(random_returns);
  if (o.json) {
    std::printf("{\"run\": \"%s\", \"env\": \"%s\", \"env_steps\": %lld, \"episodes\": %d, \"return_mean\": %.3f, "
                "\"return_std\": %.3f, \"returns\": [",
                json_escape(o.run).c_str(), json_escape(env_id).c_str(), static_cast<long long>(ainfo.env_steps),
                o.episodes, agent_stats.mean, agent_stats.stddev);
    for (size_t i = 0; i < returns.size(); ++i) std::printf("%s%.1f", i ? ", " : "", returns[i]);
    std::printf("]");
    if (o.random_baseline) {
      std::printf(", \"random_mean\": %.3f, \"random_std\": %.3f, \"random_returns\": [", random_stats.mean, random_stats.stddev);
      for (size_t i = 0; i < random_returns.size(); ++i) std::printf("%s%.1f", i ? ", " : "", random_returns[i]);
      std::printf("]");
    }
    std::printf("}\n");
  } else {
    std::printf("%s on %s (%lld env steps): return %.1f +- %.1f over %d episodes", o.run.c_str(), env_id.c_str(),
                static_cast<long long>(ainfo.env_steps), agent_stats.mean, agent_stats.stddev, o.episodes);
    if (o.random_baseline)
      std::printf("; random policy %.1f +- %.1f on the same episodes", random_stats.mean, random_stats.stddev);
    std::printf("\n");
  }
}

}  // namespace

void add_eval_command(CLI::App& app) {
  auto o = std::make_shared<EvalOptions>();
  auto* cmd = app.add_subcommand("eval", "Evaluate a trained agent: mean and std of test returns");
  cmd->add_option("--run", o->run, "Run directory or checkpoint directory")->required();
  cmd->add_option("--episodes", o->episodes, "Test episodes")->check(CLI::Range(1, 100000))->capture_default_str();
  cmd->add_option("--seed", o->seed, "The set of episodes: the same seed plays the same episodes as dn_trainer_evaluate and the "
                 "training run's test rounds with that seed")->capture_default_str();
  cmd->add_option("--env", o->env_id, "Evaluate on another env id (same action and image size)");
  cmd->add_option("--policy", o->policy, "sample_mode (best of 100 samples), mean (tanh of the mean) or sample; "
                 "default: the run's test.policy")
      ->check(CLI::IsMember({"sample_mode", "mean", "sample"}));
  cmd->add_flag("--json", o->json, "Print one JSON object");
  cmd->add_flag("!--no-random", o->random_baseline,
                "Skip the random-policy baseline (uniform actions on the same env seeds, printed beside the agent)");
  cmd->add_option("--video", o->video_dir, "Write eval-NNN.mp4 videos into this directory");
  cmd->add_option("--threads", o->threads, "Episodes played at once (the returns do not depend on it)")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  cmd->callback([o] { run_eval(*o); });
}

}  // namespace dn::cli
