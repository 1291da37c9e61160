// denoise probe: how much of the true agent state and of the noise state the signal latent x and the
// noise latent y hold. Episodes are played with the run's policy plus exploration noise, every step is
// encoded with the posterior, and ridge regressions (ridge strength chosen on validation episodes) are
// scored by R^2 on held-out test episodes.
#include <cmath>
#include <cstdio>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "cli/commands.h"
#include "cli/common.h"
#include "cli/episode.h"

namespace dn::cli {
namespace {

struct ProbeOptions {
  std::string run, env_id;
  int episodes = 10;
  uint64_t seed = 2718;
  bool json = false;
  std::string split = "blocks";
};

struct Cell {
  bool valid = false;
  dn_probe_result result = DN_PROBE_RESULT_INIT;
  std::vector<double> r2;
};

std::string num(double v, const char* fmt = "%.3f") {
  if (!std::isfinite(v)) return "null";
  char buf[32];
  std::snprintf(buf, sizeof buf, fmt, v);
  return buf;
}

void run_probe(const ProbeOptions& o) {
  if (o.split == "episodes" && o.episodes < 3)
    throw CliError("--split episodes needs --episodes >= 3 (train, validation and test episodes)");
  Agent a(o.run);
  const std::string env_id = o.env_id.empty() ? dn_agent_env_id(a.agent) : o.env_id;
  const int64_t xd = a.info.x_feature_dim, yd = a.info.y_feature_dim;
  // the last ~20% of episodes are the test split, the ~20% before them validation, the rest training
  const int n_test = std::max(1, static_cast<int>(std::lround(o.episodes * 0.2)));
  const int n_val = n_test;
  std::vector<float> xs, ys;
  std::vector<double> states, noises;
  std::vector<int32_t> split;
  int64_t state_dim = 0, noise_dim = 0;
  std::vector<std::string> noise_names;
  for (int e = 0; e < o.episodes; ++e) {
    const uint64_t seed = o.seed + static_cast<uint64_t>(e);
    const Episode ep = play_episode(a, env_id, seed, DN_ACT_EXPLORE);
    const int64_t T = ep.steps;
    state_dim = ep.state_dim;
    noise_dim = ep.noise_dim;
    if (noise_names.empty() && noise_dim) {
      Env env(env_id, seed);
      for (int64_t i = 0; i < noise_dim; ++i) {
        const char* n = dn_env_noise_state_name(env.get(), static_cast<size_t>(i));
        noise_names.push_back(n ? n : "");
      }
    }
    std::vector<float> x(static_cast<size_t>(T * xd)), y(static_cast<size_t>(T * yd));
    dn_encode_params params;
    dn_encode_params_init(&params);
    params.seed = seed;
    params.posterior_mean = 1;
    check(dn_agent_encode_sequence(a.agent, ep.frames.data(), ep.frames.size(), ep.actions.data(), ep.actions.size(),
                                   static_cast<size_t>(T), &params, x.data(), x.size(), yd ? y.data() : nullptr,
                                   y.size(), nullptr, 0));
    xs.insert(xs.end(), x.begin(), x.end());
    ys.insert(ys.end(), y.begin(), y.end());
    states.insert(states.end(), ep.state.begin(), ep.state.end());
    noises.insert(noises.end(), ep.noise.begin(), ep.noise.end());
    if (o.split == "episodes") {
      const int32_t s = e >= o.episodes - n_test ? DN_SPLIT_TEST
                        : e >= o.episodes - n_test - n_val ? DN_SPLIT_VALIDATION
                                                           : DN_SPLIT_TRAIN;
      split.insert(split.end(), static_cast<size_t>(T), s);
    } else {
      // 10 contiguous blocks per episode, 6 train / 2 validation / 2 test in an order drawn from the seed
      std::vector<int32_t> blocks{0, 0, 0, 0, 0, 0, 1, 1, 2, 2};
      std::mt19937_64 gen(seed);
      for (size_t i = blocks.size() - 1; i > 0; --i) std::swap(blocks[i], blocks[gen() % (i + 1)]);
      for (int64_t t = 0; t < T; ++t) split.push_back(blocks[static_cast<size_t>(t * 10 / T)]);
    }
    if (!o.json)
      std::fprintf(stderr, "episode %d/%d (seed %llu): %lld steps, return %.1f\n", e + 1, o.episodes,
                   static_cast<unsigned long long>(seed), static_cast<long long>(T), ep.total_reward);
  }
  const size_t rows = split.size();
  dn_probe_params pp;
  dn_probe_params_init(&pp);
  pp.split = split.data();
  auto probe = [&](const std::vector<float>& f, int64_t fd, const std::vector<double>& t, int64_t td) {
    Cell c;
    if (fd == 0 || td == 0) return c;
    c.r2.resize(static_cast<size_t>(td));
    check(dn_probe_ridge(f.data(), rows, static_cast<size_t>(fd), t.data(), static_cast<size_t>(td), &pp, &c.result,
                         c.r2.data(), c.r2.size()));
    c.valid = true;
    return c;
  };
  const Cell cells[2][2] = {{probe(xs, xd, states, state_dim), probe(xs, xd, noises, noise_dim)},
                            {probe(ys, yd, states, state_dim), probe(ys, yd, noises, noise_dim)}};
  int64_t split_rows[3] = {0, 0, 0};
  for (int32_t s : split) ++split_rows[s];
  if (o.json) {
    std::printf("{\"run\": \"%s\", \"env\": \"%s\", \"env_steps\": %lld, \"episodes\": %d, \"split\": \"%s\", \"rows\": {\"train\": %lld, "
                "\"validation\": %lld, \"test\": %lld}, \"x_dim\": %lld, \"y_dim\": %lld, \"state_dim\": %lld, "
                "\"noise_state_dim\": %lld, \"noise_state_names\": [",
                json_escape(o.run).c_str(), json_escape(env_id).c_str(), static_cast<long long>(a.info.env_steps),
                o.episodes, o.split.c_str(), static_cast<long long>(split_rows[0]), static_cast<long long>(split_rows[1]),
                static_cast<long long>(split_rows[2]), static_cast<long long>(xd), static_cast<long long>(yd),
                static_cast<long long>(state_dim), static_cast<long long>(noise_dim));
    for (size_t i = 0; i < noise_names.size(); ++i) std::printf("%s\"%s\"", i ? ", " : "", json_escape(noise_names[i]).c_str());
    std::printf("], \"r2\": {");
    const char* latent[2] = {"x", "y"};
    const char* target[2] = {"agent_state", "noise_state"};
    for (int l = 0; l < 2; ++l) {
      std::printf("%s\"%s\": {", l ? ", " : "", latent[l]);
      for (int t = 0; t < 2; ++t) {
        const Cell& c = cells[l][t];
        std::printf("%s\"%s\": ", t ? ", " : "", target[t]);
        if (!c.valid) {
          std::printf("null");
          continue;
        }
        std::printf("{\"mean\": %s, \"per_dim\": [", num(c.result.r2_mean, "%.4f").c_str());
        for (size_t i = 0; i < c.r2.size(); ++i) std::printf("%s%s", i ? ", " : "", num(c.r2[i], "%.4f").c_str());
        std::printf("], \"dims_used\": %d, \"lambda\": %g}", c.result.dims_used, c.result.lambda);
      }
      std::printf("}");
    }
    std::printf("}}\n");
    return;
  }
  auto cell = [](const Cell& c) { return c.valid ? num(c.result.r2_mean) : std::string("n/a"); };
  std::printf("probe of %s on %s (%lld env steps): held-out R^2 of ridge regressions, %d episodes split by %s "
              "(%lld train / %lld validation / %lld test steps)\n",
              o.run.c_str(), env_id.c_str(), static_cast<long long>(a.info.env_steps), o.episodes, o.split.c_str(),
              static_cast<long long>(split_rows[0]), static_cast<long long>(split_rows[1]),
              static_cast<long long>(split_rows[2]));
  std::printf("%-16s %-24s %-24s\n", "features", ("agent state (" + std::to_string(state_dim) + " dims)").c_str(),
              ("noise state (" + std::to_string(noise_dim) + " dims)").c_str());
  // Rows: the signal part (x; TIA's task latent), then the noise part (y; TIA's distractor latent).
  for (int32_t part = 0; part < 2; ++part) {
    const char* name = dn_agent_feature_group_name(a.agent, part);
    const std::string label = std::string(name ? name : part == 0 ? "x" : "y") + " (" + std::to_string(part == 0 ? xd : yd) + ")";
    std::printf("%-16s %-24s %-24s\n", label.c_str(), cell(cells[part][0]).c_str(), cell(cells[part][1]).c_str());
  }
}

}  // namespace

void add_probe_command(CLI::App& app) {
  auto o = std::make_shared<ProbeOptions>();
  auto* cmd = app.add_subcommand("probe", "Held-out R^2 of linear probes from x and y to the agent and noise states");
  cmd->add_option("--run", o->run, "Run directory or checkpoint directory")->required();
  cmd->add_option("--env", o->env_id, "Play another env id (same action and image size)");
  cmd->add_option("--episodes", o->episodes, "Episodes")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  cmd->add_option("--seed", o->seed, "Seed of episode 0; episode i uses seed + i")->capture_default_str();
  cmd->add_option("--split", o->split,
                  "blocks: each episode's 10 blocks of steps go 6/2/2 to train/validation/test; episodes: the last "
                  "~20% of episodes are test, the ~20% before them validation")
      ->check(CLI::IsMember({"blocks", "episodes"}))
      ->capture_default_str();
  cmd->add_flag("--json", o->json, "Print one JSON object");
  cmd->callback([o] { run_probe(*o); });
}

}  // namespace dn::cli
