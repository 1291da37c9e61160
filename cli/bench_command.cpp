// denoise bench: timing of environments (and, later, networks and training), single-threaded.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <vector>

#include "cli/commands.h"
#include "cli/common.h"

namespace dn::cli {
namespace {

struct EnvBenchOptions {
  std::string env_id = "reacher_easy";
  int steps = 2000;
  int repeats = 5;
  uint64_t seed = 0;
  bool json = false;
};

// Agent steps per second over `steps` random-action steps (resetting at episode ends), with or
// without rendering each observation. The median of `repeats` timed runs, after one warm-up run.
double env_steps_per_second(const EnvBenchOptions& o, bool pixels) {
  Env env(o.env_id, o.seed);
  std::vector<uint8_t> obs(env.obs_size());
  uint8_t* obs_ptr = pixels ? obs.data() : nullptr;
  const size_t obs_size = pixels ? obs.size() : 0;
  std::vector<float> action(env.info().action_dim);
  UniformActions actions(o.seed);
  dn_step_result result = DN_STEP_RESULT_INIT;
  std::vector<double> rates;
  check(dn_env_reset(env.get(), obs_ptr, obs_size));
  for (int run = 0; run <= o.repeats; ++run) {
    const auto start = std::chrono::steady_clock::now();
    for (int i = 0; i < o.steps; ++i) {
      actions.fill(action);
      check(dn_env_step(env.get(), action.data(), action.size(), obs_ptr, obs_size, &result));
      if (result.truncated || result.terminated) check(dn_env_reset(env.get(), obs_ptr, obs_size));
    }
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (run > 0) rates.push_back(o.steps / seconds);  // run 0 warms caches and the GL pipeline
  }
  std::sort(rates.begin(), rates.end());
  return rates[rates.size() / 2];
}

void run_env_bench(const EnvBenchOptions& o) {
  const double physics = env_steps_per_second(o, false);
  const double pixels = env_steps_per_second(o, true);
  // Rendering cost per agent step, derived from the two rates measured in this process.
  const double render_ms = 1000.0 * (1.0 / pixels - 1.0 / physics);
  if (o.json) {
    for (const auto& [mode, rate] : {std::pair{"physics", physics}, std::pair{"pixels", pixels}})
      std::printf("{\"bench\": \"env\", \"env\": \"%s\", \"mode\": \"%s\", \"steps_per_s\": %.1f, \"threads\": 1, "
                  "\"steps\": %d, \"repeats\": %d}\n",
                  json_escape(o.env_id).c_str(), mode, rate, o.steps, o.repeats);
    std::printf("{\"bench\": \"env\", \"env\": \"%s\", \"mode\": \"ratio\", \"pixels_over_physics\": %.4f, "
                "\"render_ms_per_step\": %.4f}\n",
                json_escape(o.env_id).c_str(), pixels / physics, render_ms);
  } else {
    std::printf("env %s, single-threaded, median of %d runs of %d agent steps (random actions)\n", o.env_id.c_str(),
                o.repeats, o.steps);
    std::printf("  physics only      : %10.1f agent steps/s\n", physics);
    std::printf("  physics + pixels  : %10.1f agent steps/s  (%.3fx of physics only; %.3f ms render per step)\n",
                pixels, pixels / physics, render_ms);
  }
}

}  // namespace

void add_bench_command(CLI::App& app) {
  auto* bench = app.add_subcommand("bench", "Benchmarks (median timings, ratios against a baseline in the same run)");
  bench->require_subcommand(1);
  auto opts = std::make_shared<EnvBenchOptions>();
  auto* env = bench->add_subcommand("env", "Agent steps per second: physics only, and physics + 64x64 render");
  env->add_option("--env", opts->env_id, "Environment id")->capture_default_str();
  env->add_option("--steps", opts->steps, "Agent steps per timed run")->check(CLI::Range(1, 100000000))->capture_default_str();
  env->add_option("--repeats", opts->repeats, "Timed runs (the median is reported)")->check(CLI::Range(1, 1000))->capture_default_str();
  env->add_option("--seed", opts->seed, "Env and action seed")->capture_default_str();
  env->add_flag("--json", opts->json, "One JSON object per line");
  env->callback([opts] { run_env_bench(*opts); });
}

}  // namespace dn::cli
