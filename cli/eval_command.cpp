// denoise eval: play test episodes with a trained agent (its run's test policy, or --policy) and report the returns.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <exception>
#include <memory>
#include <mutex>
#include <random>
#include <thread>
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

// The yardstick printed beside the agent: uniform random actions in [-1, 1] on the same env seeds. The
// actions come from their own stream (mt19937_64 seeded with the episode seed; 53-bit uniforms, the same
// on every standard library), so the baseline does not depend on the agent.
double play_random_episode(const std::string& env_id, int32_t action_repeat, uint64_t seed) {
  Env env(env_id, seed, action_repeat);
  std::mt19937_64 rng(seed ^ 0x72616e646f6d5f61ull);  // "random_a"
  std::vector<uint8_t> obs(env.obs_size());
  std::vector<float> action(static_cast<size_t>(env.info().action_dim));
  check(dn_env_reset(env.get(), obs.data(), obs.size()));
  double total = 0;
  dn_step_result r = DN_STEP_RESULT_INIT;
  do {
    for (float& a : action) a = static_cast<float>(2.0 * static_cast<double>(rng() >> 11) * 0x1.0p-53 - 1.0);
    check(dn_env_step(env.get(), action.data(), action.size(), obs.data(), obs.size(), &r));
    total += r.reward;
  } while (!r.terminated && !r.truncated);
  return total;
}

int32_t act_mode(const std::string& policy, int32_t run_default) {
  if (policy.empty()) return run_default;
  if (policy == "mean") return DN_ACT_MEAN;
  if (policy == "sample") return DN_ACT_SAMPLE;
  return DN_ACT_MODE;  // "sample_mode" (CLI11 checks the choices)
}

// One test episode: a fresh env and agent state, both seeded by `seed`; the return.
double play_episode(dn_agent* agent, const dn_agent_info& ainfo, const std::string& env_id, int32_t mode, uint64_t seed,
                    const std::string& video_path) {
  Env env(env_id, seed, ainfo.action_repeat);
  if (env.info().action_dim != ainfo.action_dim || env.info().obs_height != ainfo.obs_height)
    throw CliError("env " + env_id + " does not match the agent's action or image size");
  dn_agent_state* state = nullptr;
  check(dn_agent_state_create(agent, seed, &state));
  std::unique_ptr<dn_agent_state, void (*)(dn_agent_state*)> state_owner(state, dn_agent_state_destroy);
  std::vector<uint8_t> obs(env.obs_size());
  std::vector<float> action(static_cast<size_t>(ainfo.action_dim));
  std::unique_ptr<VideoFile> video;
  if (!video_path.empty())
    video = std::make_unique<VideoFile>(video_path, env.info().obs_width, env.info().obs_height,
                                        1.0 / (env.info().control_timestep * env.info().action_repeat), 4);
  check(dn_env_reset(env.get(), obs.data(), obs.size()));
  if (video) video->write(obs.data());
  double total = 0;
  dn_step_result r = DN_STEP_RESULT_INIT;
  do {
    check(dn_agent_act(agent, state, obs.data(), obs.size(), mode, action.data(), action.size()));
    check(dn_env_step(env.get(), action.data(), action.size(), obs.data(), obs.size(), &r));
    total += r.reward;
    if (video) video->write(obs.data());
  } while (!r.terminated && !r.truncated);
  return total;
}

void run_eval(const EvalOptions& o) {
  dn_agent* agent = nullptr;
  check(dn_agent_load(&agent, o.run.c_str()));
  std::unique_ptr<dn_agent, void (*)(dn_agent*)> owner(agent, dn_agent_destroy);
  dn_agent_info ainfo = DN_AGENT_INFO_INIT;
  check(dn_agent_get_info(agent, &ainfo));
  const std::string env_id = o.env_id.empty() ? dn_agent_env_id(agent) : o.env_id;
  const int32_t mode = act_mode(o.policy, ainfo.test_mode);
  if (!o.video_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(o.video_dir, ec);
    if (ec) throw CliError("cannot create " + o.video_dir + ": " + ec.message());
  }
  // Episodes are independent (own env, own agent state, own seed) and the agent is shared read-only, so
  // they run on `threads` workers; each return lands in its episode's slot: the same output for any count.
  std::vector<double> returns(static_cast<size_t>(o.episodes)), random_returns(static_cast<size_t>(o.episodes));
  std::atomic<int> next{0};
  std::mutex mutex;  // guards `failure` and the progress lines
  std::exception_ptr failure;
  auto worker = [&] {
    for (int e = next++; e < o.episodes; e = next++) {
      const uint64_t seed = o.seed + static_cast<uint64_t>(e);
      std::string video_path;
      if (!o.video_dir.empty()) {
        char name[64];
        std::snprintf(name, sizeof name, "eval-%03d.mp4", e);
        video_path = (std::filesystem::path(o.video_dir) / name).string();
      }
      try {
        returns[static_cast<size_t>(e)] = play_episode(agent, ainfo, env_id, mode, seed, video_path);
        if (o.random_baseline) random_returns[static_cast<size_t>(e)] = play_random_episode(env_id, ainfo.action_repeat, seed);
      } catch (...) {
        const std::lock_guard lock(mutex);
        if (!failure) failure = std::current_exception();
        next = o.episodes;  // the others stop after their current episode
        return;
      }
      if (!o.json) {
        const std::lock_guard lock(mutex);
        std::fprintf(stderr, "episode %d/%d (seed %llu): return %.1f", e + 1, o.episodes,
                     static_cast<unsigned long long>(seed), returns[static_cast<size_t>(e)]);
        if (o.random_baseline) std::fprintf(stderr, " (random policy %.1f)", random_returns[static_cast<size_t>(e)]);
        std::fprintf(stderr, "\n");
      }
    }
  };
  const int threads = std::min(o.threads, o.episodes);
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);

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
  cmd->add_option("--seed", o->seed, "Seed of episode 0; episode i uses seed + i")->capture_default_str();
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
