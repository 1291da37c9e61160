// denoise bench: timing of environments (and, later, networks and training), single-threaded.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>
#include <vector>

#include "cli/commands.h"
#include "cli/common.h"

namespace dn::cli {
namespace {

struct EnvBenchOptions {
  std::vector<std::string> env_ids{"reacher_easy"};
  int steps = 2000;
  int repeats = 5;
  uint64_t seed = 0;
  bool json = false;
};

// One timed configuration: an env stepped with random actions, rendering each observation or not.
struct EnvRun {
  std::unique_ptr<Env> env;
  std::vector<uint8_t> obs;
  bool pixels;
  UniformActions actions;
  std::vector<double> rates;

  EnvRun(const std::string& id, uint64_t seed, bool with_pixels)
      : env(std::make_unique<Env>(id, seed)), obs(env->obs_size()), pixels(with_pixels), actions(seed) {
    check(dn_env_reset(env->get(), obs_ptr(), obs_size()));
  }
  uint8_t* obs_ptr() { return pixels ? obs.data() : nullptr; }
  size_t obs_size() const { return pixels ? obs.size() : 0; }

  // Agent steps per second over `steps` steps, resetting at episode ends.
  double time(int steps) {
    std::vector<float> action(env->info().action_dim);
    dn_step_result result = DN_STEP_RESULT_INIT;
    const auto start = std::chrono::steady_clock::now();
    for (int i = 0; i < steps; ++i) {
      actions.fill(action);
      check(dn_env_step(env->get(), action.data(), action.size(), obs_ptr(), obs_size(), &result));
      if (result.truncated || result.terminated) check(dn_env_reset(env->get(), obs_ptr(), obs_size()));
    }
    return steps / std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  double median() {
    std::sort(rates.begin(), rates.end());
    return rates[rates.size() / 2];
  }
};

// Each env is measured physics-only and with pixels. Timed runs of all configurations are interleaved
// (so machine noise hits them alike) after one warm-up run each; medians are reported. The first env is
// the baseline of the pixel-step cost ratios, so `--env reacher_easy,reacher_easy_video_background`
// shows a distractor's overhead.
void run_env_bench(const EnvBenchOptions& o) {
  std::vector<EnvRun> runs;
  for (const auto& id : o.env_ids) {
    runs.emplace_back(id, o.seed, false);
    runs.emplace_back(id, o.seed, true);
  }
  for (int repeat = 0; repeat <= o.repeats; ++repeat)
    for (auto& run : runs) {
      const double rate = run.time(o.steps);
      if (repeat > 0) run.rates.push_back(rate);
    }
  const double baseline_pixels = runs[1].median();
  for (size_t i = 0; i < o.env_ids.size(); ++i) {
    const std::string& id = o.env_ids[i];
    const double physics = runs[2 * i].median(), pixels = runs[2 * i + 1].median();
    // Rendering (and distractor) cost per agent step, from the two rates measured in this process.
    const double render_ms = 1000.0 * (1.0 / pixels - 1.0 / physics);
    const double cost_vs_baseline = baseline_pixels / pixels;
    if (o.json) {
      for (const auto& [mode, rate] : {std::pair{"physics", physics}, std::pair{"pixels", pixels}})
        std::printf("{\"bench\": \"env\", \"env\": \"%s\", \"mode\": \"%s\", \"steps_per_s\": %.1f, \"threads\": 1, "
                    "\"steps\": %d, \"repeats\": %d}\n",
                    json_escape(id).c_str(), mode, rate, o.steps, o.repeats);
      std::printf("{\"bench\": \"env\", \"env\": \"%s\", \"mode\": \"ratio\", \"pixels_over_physics\": %.4f, "
                  "\"render_ms_per_step\": %.4f, \"pixel_step_cost_vs_baseline\": %.4f, \"baseline\": \"%s\"}\n",
                  json_escape(id).c_str(), pixels / physics, render_ms, cost_vs_baseline,
                  json_escape(o.env_ids.front()).c_str());
    } else {
      std::printf("env %s, single-threaded, median of %d runs of %d agent steps (random actions)\n", id.c_str(),
                  o.repeats, o.steps);
      std::printf("  physics only      : %10.1f agent steps/s\n", physics);
      std::printf("  physics + pixels  : %10.1f agent steps/s  (%.3f ms render per step)\n", pixels, render_ms);
      if (i > 0) std::printf("  pixel step cost   : %10.3fx of %s\n", cost_vs_baseline, o.env_ids.front().c_str());
    }
  }
}

}  // namespace

void add_bench_command(CLI::App& app) {
  auto* bench = app.add_subcommand("bench", "Benchmarks (median timings, ratios against a baseline in the same run)");
  bench->require_subcommand(1);
  auto opts = std::make_shared<EnvBenchOptions>();
  auto* env = bench->add_subcommand("env", "Agent steps per second: physics only, and physics + 64x64 render");
  env->add_option("--env", opts->env_ids, "Environment ids (repeat or comma-separate); the first is the baseline")
      ->delimiter(',')
      ->capture_default_str();
  env->add_option("--steps", opts->steps, "Agent steps per timed run")->check(CLI::Range(1, 100000000))->capture_default_str();
  env->add_option("--repeats", opts->repeats, "Timed runs (the median is reported)")->check(CLI::Range(1, 1000))->capture_default_str();
  env->add_option("--seed", opts->seed, "Env and action seed")->capture_default_str();
  env->add_flag("--json", opts->json, "One JSON object per line");
  env->callback([opts] { run_env_bench(*opts); });
}

}  // namespace dn::cli
