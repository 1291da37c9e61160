// The trainer end to end on the debug preset: train, checkpoint, resume (bytes equal to an uninterrupted
// run), evaluate, refuse mismatched or corrupt checkpoints. Plus the policy learner's pieces.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

#include "agent/actor_critic.h"
#include "core/error.h"
#include "nn/safetensors.h"
#include "nn/tape.h"
#include "train/checkpoint.h"
#include "train/loaded_agent.h"
#include "train/trainer.h"
#include "tests/common/status_of.h"

namespace fs = std::filesystem;
using dn::train::Config;
using dn::train::Trainer;

using dn::test::status_of;

namespace {

std::string fresh_dir(const std::string& name) {
  // Per process, so concurrent runs of this test (two build trees) never share a run directory.
  const fs::path p = fs::temp_directory_path() / ("denoise_trainer_test_" + std::to_string(::getpid()) + "_" + name);
  fs::remove_all(p);
  return p.string();
}

std::string read_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

Config debug_config() {
  Config c = Config::preset("debug");
  c.set("env.id=reacher_easy");
  return c;
}

// metrics.jsonl without the wall-clock entries (throughput differs between runs; nothing else may).
std::vector<std::string> deterministic_metrics(const std::string& run) {
  std::ifstream in(fs::path(run) / "metrics.jsonl");
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) {
    if (line.find("\"time/wall_s\"") != std::string::npos) continue;  // one per run call: a resumed run has two
    std::string kept;
    std::stringstream fields(line.substr(1, line.size() - 2));
    for (std::string f; std::getline(fields, f, ',');)
      if (f.find("per_s") == std::string::npos && f.find("fps/") == std::string::npos) kept += f + ",";
    lines.push_back(kept);
  }
  return lines;
}

// Train `total` env steps into `run` in two calls: the first stopped by its progress callback at 1500
// env steps, the second a fresh trainer that resumes from the checkpoint.
void train_stopped_at_1500_then_resumed(const Config& config, const std::string& run, int64_t total) {
  {
    Trainer t(config, run, 1);
    CHECK_FALSE(t.run(total, [](const dn::train::Metrics& m) {
      for (const auto& [k, v] : m)
        if (k == "env_steps") return v < 1500;
      return true;
    }));
  }
  Trainer t(config, run, 1);
  CHECK(t.resumed());
  CHECK(t.run(total, {}));
}

// A loaded agent, rebuilt from the run's config, plays the trainer's test episodes for a seed.
void check_agent_plays_trainer_episodes(const Config& config, const std::string& run) {
  const auto agent = dn::train::LoadedAgent::load(run);
  dn::train::EvalOptions o;
  o.episodes = 2;
  o.seed = 5;
  o.mode = dn::agent::ActionMode::Mean;
  Trainer t(config, run, 2);
  CHECK(t.evaluate(2, 5, dn::agent::ActionMode::Mean).returns == dn::train::run_test_episodes(agent->config, *agent->nets, o).returns);
}

}  // namespace

TEST_CASE("trainer: debug preset trains, checkpoints, and a stopped then resumed run equals an uninterrupted one") {
  const std::string whole = fresh_dir("whole"), parts = fresh_dir("parts");
  const Config config = debug_config();
  const int64_t total = 3000;  // prefill 1000, then train rounds every 500, tests and checkpoints every 1000
  {
    Trainer t(config, whole, 1);
    CHECK(t.run(total, {}));
    CHECK(t.env_steps() == total);
    CHECK(t.updates() == 4 * config.get_int("train.iterations"));  // rounds at 1000, 1500, 2000, 2500
    // The closing record splits this call's wall time; every part ran, and the parts add up to it.
    std::map<std::string, double> m(t.last_metrics().begin(), t.last_metrics().end());
    REQUIRE(m.count("time/wall_s"));
    double parts = 0, fractions = 0;
    for (const char* part : {"env", "act", "replay", "model_update", "policy_update", "test", "checkpoint"}) {
      INFO(part);
      CHECK(m.at(std::string("time/") + part + "_s") > 0);
      parts += m.at(std::string("time/") + part + "_s");
      fractions += m.at(std::string("time/frac/") + part);
    }
    CHECK(parts <= m.at("time/wall_s"));
    CHECK(parts + m.at("time/other_s") == doctest::Approx(m.at("time/wall_s")));
    CHECK(fractions + m.at("time/frac/other") == doctest::Approx(1.0));
  }
  {
    // Stop from the progress callback at the first logged step after 1500 env steps: the run finishes
    // its episode (episodes are 500 agent steps = 1000 env steps), checkpoints and returns false.
    Trainer t(config, parts, 1);
    CHECK_FALSE(t.resumed());
    const bool finished = t.run(total, [](const dn::train::Metrics& m) {
      for (const auto& [k, v] : m)
        if (k == "env_steps") return v < 1500;
      return true;
    });
    CHECK_FALSE(finished);
    CHECK(t.env_steps() == 2000);
  }
  {
    Trainer t(config, parts, 1);
    CHECK(t.resumed());
    CHECK(t.env_steps() == 2000);
    CHECK(t.run(total, {}));
  }
  // Same metrics (to the last digit) and the same final weights, optimiser moments and counters.
  CHECK(deterministic_metrics(whole) == deterministic_metrics(parts));
  CHECK(deterministic_metrics(whole).size() >= 6);
  for (const char* f : {"model.safetensors", "optim.safetensors", "state.json"}) {
    INFO(f);
    CHECK(read_bytes(fs::path(whole) / "ckpt/3000" / f) == read_bytes(fs::path(parts) / "ckpt/3000" / f));
  }
  CHECK(read_bytes(fs::path(whole) / "ckpt/latest").rfind("3000", 0) == 0);
  CHECK(fs::exists(fs::path(whole) / "replay/episode-000002.safetensors"));
  Config resolved = config;  // RUN/config.toml holds the resolved config (per-env values filled in)
  resolved.resolve_env_defaults();
  CHECK(read_bytes(fs::path(whole) / "config.toml") == resolved.to_toml());

  // Re-running to the same total is a no-op that keeps the checkpoint; a larger total continues.
  {
    Trainer t(config, whole, 1);
    CHECK(t.run(total, {}));
    CHECK(t.env_steps() == total);
    CHECK(t.run(total + 1000, {}));
    CHECK(t.env_steps() == total + 1000);
    // Evaluation is deterministic for a seed, and returns lie in reacher's range [0, 500].
    const auto a = t.evaluate(2, 77, t.test_mode()), b = t.evaluate(2, 77, t.test_mode());
    REQUIRE(a.returns.size() == 2);
    CHECK(a.returns == b.returns);
    for (double r : a.returns) CHECK((r >= 0 && r <= 500));
    CHECK(a.mean == doctest::Approx((a.returns[0] + a.returns[1]) / 2));
  }
  if (!getenv("DENOISE_KEEP_TEST_RUNS")) {
    fs::remove_all(whole);
    fs::remove_all(parts);
  }
}

TEST_CASE("trainer: latent SAC and state SAC train, name their tensors by component and resume bit-exactly") {
  Config latent = debug_config();
  latent.set("policy.kind=sac");
  Config state = debug_config();
  state.apply_model_variant("state", "debug");
  for (const auto& [name, config] : {std::pair<std::string, Config>{"latent", latent}, {"state", state}}) {
    CAPTURE(name);
    const bool on_state = name == "state";
    const std::string whole = fresh_dir("sac_whole_" + name), parts = fresh_dir("sac_parts_" + name);
    const int64_t total = 3000;
    {
      Trainer t(config, whole, 1);
      CHECK(t.run(total, {}));
      int rounds = 0;
      for (const auto& line : deterministic_metrics(whole)) rounds += line.find("train/policy/q_loss") != std::string::npos;
      // Every train round logged the SAC terms: 4 rounds of the world-model schedule; state SAC trains
      // every 10 env steps once the replay holds a complete episode (reacher's 1000 steps at repeat 1).
      CHECK(rounds == (on_state ? 200 : 4));
      CHECK(t.updates() == (on_state ? 2000 : 4 * config.get_int("train.iterations")));
    }
    train_stopped_at_1500_then_resumed(config, parts, total);
    CHECK(deterministic_metrics(whole) == deterministic_metrics(parts));
    for (const char* f : {"model.safetensors", "optim.safetensors", "state.json"}) {
      INFO(f);
      CHECK(read_bytes(fs::path(whole) / "ckpt/3000" / f) == read_bytes(fs::path(parts) / "ckpt/3000" / f));
    }
    const auto weights = dn::nn::load_safetensors((fs::path(whole) / "ckpt/3000/model.safetensors").string());
    CHECK(weights.tensors.count("model.rssm.encoder.conv0.weight") == (on_state ? 0 : 1));
    for (const char* tensor : {"policy.sac.actor.net.0.weight", "policy.sac.q1.0.weight", "policy.sac.q2_target.0.weight",
                               "policy.sac.log_alpha.value"}) {
      INFO(tensor);
      CHECK(weights.tensors.count(tensor) == 1);
    }
    const auto moments = dn::nn::load_safetensors((fs::path(whole) / "ckpt/3000/optim.safetensors").string());
    CHECK(moments.metadata.at("policy.sac.q1_opt.step") == std::to_string(on_state ? 2000 : 4 * config.get_int("train.iterations")));
    // A loaded agent is rebuilt from the run's config and plays the trainer's episodes for a seed.
    const auto agent = dn::train::LoadedAgent::load(whole);
    CHECK(std::string(agent->nets->policy->kind()) == "sac");
    CHECK(agent->nets->acts_on_state() == on_state);
    dn::train::EvalOptions o;
    o.episodes = 2;
    o.seed = 5;
    o.mode = dn::agent::ActionMode::Mean;
    o.random_baseline = true;
    const auto from_agent = dn::train::run_test_episodes(agent->config, *agent->nets, o);
    Trainer t(config, whole, 2);
    CHECK(t.evaluate(2, 5, dn::agent::ActionMode::Mean).returns == from_agent.returns);
    for (double r : from_agent.random_returns) CHECK((r >= 0 && r <= 1000));
    if (!getenv("DENOISE_KEEP_TEST_RUNS")) {
      fs::remove_all(whole);
      fs::remove_all(parts);
    }
  }
}

TEST_CASE("trainer: CURL, DBC and PI-SAC train on frame stacks, name their tensors by component and resume bit-exactly") {
  struct Case {
    const char* kind;
    int64_t repeat, iterations, updates, actor_steps, frames;
    const char* first_conv;
    std::vector<const char*> tensors;
  };
  const std::vector<Case> cases{
      // CURL: action repeat 4 on reacher (0 resolved per env), one update per agent step (100 env steps / 4),
      // the actor every second update.
      {"curl", 4, 25, 500, 250, 251, "encoder.0.weight",
       {"policy.curl.encoder.0.weight", "policy.curl.critic_head.ln.weight", "policy.curl.actor.net.0.weight",
        "policy.curl.encoder_target.1.bias", "policy.curl.bilinear.value", "policy.curl.q2_target.0.weight"}},
      // DBC: action repeat 2 on every task.
      {"dbc", 2, 50, 1000, 500, 501, "encoder.0.weight",
       {"policy.dbc.encoder.0.weight", "policy.dbc.transition.fc_sigma.weight", "policy.dbc.reward_decoder.out.bias",
        "policy.dbc.actor_head.fc.weight"}},
      // PI-SAC: repeat 4, windows of 5 steps, 10 CEB-only updates (debug) before SAC, the actor every SAC update.
      {"pisac", 4, 25, 500, 490, 251, "encoder.conv0.weight",
       {"policy.pisac.encoder.conv0.weight", "policy.pisac.encoder.frn1.tau", "policy.pisac.forward_head.bn.gamma",
        "policy.pisac.backward_head.net.4.weight", "policy.pisac.encoder_backward.ln.bias", "policy.pisac.q1_target.0.weight"}}};
  for (const Case& k : cases) {
    CAPTURE(k.kind);
    Config config = debug_config();
    config.apply_model_variant(k.kind, "debug");
    const std::string whole = fresh_dir(std::string(k.kind) + "_whole"), parts = fresh_dir(std::string(k.kind) + "_parts");
    const int64_t total = 3000;
    {
      Trainer t(config, whole, 1);
      CHECK(t.config().get_int("env.action_repeat") == k.repeat);
      CHECK(t.config().get_int("train.iterations") == k.iterations);
      CHECK(t.run(total, {}));
      int rounds = 0;
      for (const auto& line : deterministic_metrics(whole)) rounds += line.find("train/policy/q_loss") != std::string::npos;
      // Rounds every 100 env steps once the replay holds a complete episode (1000 env steps): 1000 .. 2900.
      CHECK(rounds == 20);
      CHECK(t.updates() == k.updates);
    }
    train_stopped_at_1500_then_resumed(config, parts, total);
    CHECK(deterministic_metrics(whole) == deterministic_metrics(parts));
    for (const char* f : {"model.safetensors", "optim.safetensors", "state.json"}) {
      INFO(f);
      CHECK(read_bytes(fs::path(whole) / "ckpt/3000" / f) == read_bytes(fs::path(parts) / "ckpt/3000" / f));
    }
    const auto weights = dn::nn::load_safetensors((fs::path(whole) / "ckpt/3000/model.safetensors").string());
    for (const char* tensor : k.tensors) {
      INFO(tensor);
      CHECK(weights.tensors.count(tensor) == 1);
    }
    CHECK(weights.tensors.at(std::string("policy.") + k.kind + "." + k.first_conv).shape() == dn::nn::Shape{4, 9, 3, 3});  // 3 RGB frames
    const auto moments = dn::nn::load_safetensors((fs::path(whole) / "ckpt/3000/optim.safetensors").string());
    const std::string every_update = k.kind == std::string("pisac") ? ".ceb_forward_head_opt.step" : ".q1_opt.step";
    CHECK(moments.metadata.at(std::string("policy.") + k.kind + every_update) == std::to_string(k.updates));
    CHECK(moments.metadata.at(std::string("policy.") + k.kind + ".actor_opt.step") == std::to_string(k.actor_steps));
    // The replay keeps single frames at the render size; the learner stacks them.
    const auto episode = dn::nn::load_safetensors((fs::path(whole) / "replay/episode-000000.safetensors").string());
    CHECK(episode.byte_tensors.at("frames").shape == dn::nn::Shape{k.frames, 24, 24, 3});
    CHECK(dn::train::LoadedAgent::load(whole)->nets->acts_on_frames());
    check_agent_plays_trainer_episodes(config, whole);
    if (!getenv("DENOISE_KEEP_TEST_RUNS")) {
      fs::remove_all(whole);
      fs::remove_all(parts);
    }
  }
}

TEST_CASE("trainer: TIA trains with both learners, names its tensors and optimisers by component and resumes bit-exactly") {
  for (const std::string learner : {"backprop", "sac"}) {
    CAPTURE(learner);
    Config config = debug_config();
    config.apply_model_variant("tia", "debug");
    config.set("policy.kind", learner);
    const std::string whole = fresh_dir("tia_whole_" + learner), parts = fresh_dir("tia_parts_" + learner);
    const int64_t total = 3000;
    {
      Trainer t(config, whole, 1);
      CHECK(t.run(total, {}));
    }
    train_stopped_at_1500_then_resumed(config, parts, total);
    const auto lines = deterministic_metrics(whole);
    CHECK(lines == deterministic_metrics(parts));
    bool logged = false;
    for (const auto& line : lines) logged |= line.find("train/loss/reward_adversary") != std::string::npos;
    CHECK(logged);
    for (const char* f : {"model.safetensors", "optim.safetensors", "state.json"}) {
      INFO(f);
      CHECK(read_bytes(fs::path(whole) / "ckpt/3000" / f) == read_bytes(fs::path(parts) / "ckpt/3000" / f));
    }
    const auto weights = dn::nn::load_safetensors((fs::path(whole) / "ckpt/3000/model.safetensors").string());
    for (const char* tensor : {"model.tia.task_encoder.conv0.weight", "model.tia.distractor_transition.x_gru.weight_ih",
                               "model.tia.mask.weight", "model.tia.adversarial_reward.0.weight"}) {
      INFO(tensor);
      CHECK(weights.tensors.count(tensor) == 1);
    }
    // Four model-side Adams; the adversary's took reward_opt_iters steps per model update.
    const int64_t updates = 4 * config.get_int("train.iterations");
    const auto moments = dn::nn::load_safetensors((fs::path(whole) / "ckpt/3000/optim.safetensors").string());
    for (const char* opt : {"task_adam", "distractor_adam", "decode_adam"})
      CHECK(moments.metadata.at(std::string("model.tia.") + opt + ".step") == std::to_string(updates));
    CHECK(moments.metadata.at("model.tia.adversary_adam.step") ==
          std::to_string(updates * config.get_int("model.tia.reward_opt_iters")));
    // The loaded agent acts on the task branch and plays the trainer's episodes for a seed.
    const auto agent = dn::train::LoadedAgent::load(whole);
    CHECK(std::string(agent->nets->model->kind()) == "tia");
    CHECK(agent->nets->model->feature_groups()[0].name == "task");
    dn::train::EvalOptions o;
    o.episodes = 2;
    o.seed = 5;
    o.mode = dn::agent::ActionMode::Mean;
    Trainer t(config, whole, 2);
    CHECK(t.evaluate(2, 5, dn::agent::ActionMode::Mean).returns == dn::train::run_test_episodes(agent->config, *agent->nets, o).returns);
    if (!getenv("DENOISE_KEEP_TEST_RUNS")) {
      fs::remove_all(whole);
      fs::remove_all(parts);
    }
  }
}

TEST_CASE("policy: TIA's paper sizes with the actor and value nets have 7,475,567 parameters on reacher (tia.md §9.2)") {
  Config c = Config::preset("paper");
  c.apply_model_variant("tia", "paper");
  c.set("env.id=reacher_easy");
  c.resolve_env_defaults();
  dn::train::Networks nets(c, 2, 64);
  int64_t n = 0;
  for (auto* p : nets.model->parameters()) n += p->value.numel();
  const auto& backprop = dynamic_cast<const dn::agent::DynamicsBackprop&>(*nets.policy);
  for (auto* p : backprop.actor().parameters()) n += p->value.numel();
  for (auto* p : backprop.value_net().parameters()) n += p->value.numel();
  CHECK(n == 7475567);
}

TEST_CASE("trainer: a checkpoint of the first format (model., actor., value.) loads under today's names") {
  const std::string run = fresh_dir("first_format");
  const Config config = debug_config();
  {
    Trainer t(config, run, 1);
    CHECK(t.run(1000, {}));
  }
  // Rewrite the checkpoint's files with the names and formats sessions before the learner components wrote.
  const fs::path ckpt = fs::path(run) / "ckpt/1000";
  auto rewrite = [&](const char* file, const char* format,
                     const std::vector<std::pair<std::string, std::string>>& renames) {
    const auto content = dn::nn::load_safetensors((ckpt / file).string());
    auto rename = [&](const std::string& name) {
      for (const auto& [from, to] : renames)
        if (name.rfind(from, 0) == 0) return to + name.substr(from.size());
      return name;
    };
    dn::nn::TensorRefs refs;
    for (const auto& [name, t] : content.tensors) refs.emplace_back(rename(name), &t);
    dn::nn::Metadata meta{{"format", format}};
    for (const auto& [k, v] : content.metadata)
      if (k != "format") meta[rename(k)] = v;
    dn::nn::save_safetensors((ckpt / file).string(), refs, meta);
  };
  const auto before = dn::train::LoadedAgent::load(run);
  rewrite("model.safetensors", "denoise-model-1",
          {{"model.rssm.", "model."}, {"policy.backprop.actor.", "actor."}, {"policy.backprop.value.", "value."}});
  rewrite("optim.safetensors", "denoise-optim-1",
          {{"model.rssm.adam.", "model_opt."}, {"policy.backprop.actor_adam.", "actor_opt."},
           {"policy.backprop.value_adam.", "value_opt."}});
  const auto after = dn::train::LoadedAgent::load(run);
  const auto a = before->nets->parameter_tensors(), b = after->nets->parameter_tensors();
  REQUIRE(a.size() == b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    INFO(a[i].first);
    CHECK(a[i].first == b[i].first);
    CHECK(std::vector<float>(a[i].second->data(), a[i].second->data() + a[i].second->numel()) ==
          std::vector<float>(b[i].second->data(), b[i].second->data() + b[i].second->numel()));
  }
  Trainer resumed(config, run, 1);  // the optimiser moments load too
  CHECK(resumed.resumed());
  CHECK(resumed.run(2000, {}));
  if (!getenv("DENOISE_KEEP_TEST_RUNS")) fs::remove_all(run);
}

TEST_CASE("trainer: a checkpoint made with another config, or a corrupt one, is refused with a clear error") {
  const std::string run = fresh_dir("refuse");
  const Config config = debug_config();
  {
    Trainer t(config, run, 1);
    t.run(1000, {});
  }
  const std::string before = read_bytes(fs::path(run) / "ckpt/1000/model.safetensors");
  Config other = config;
  other.set("train.batch_size=5");
  std::string message;
  CHECK(status_of([&] { Trainer t(other, run, 1); }, &message) == DN_EINVAL);
  CHECK(message.find("train.batch_size") != std::string::npos);
  CHECK(message.find("4 vs 5") != std::string::npos);
  // Nothing was lost or overwritten by the refused attempt.
  CHECK(read_bytes(fs::path(run) / "ckpt/1000/model.safetensors") == before);

  // Truncated weights: a format error naming the file; the run directory is left as it was.
  {
    std::ofstream out(fs::path(run) / "ckpt/1000/model.safetensors", std::ios::binary | std::ios::trunc);
    out << before.substr(0, before.size() / 2);
  }
  CHECK(status_of([&] { Trainer t(config, run, 1); }, &message) == DN_EFORMAT);
  CHECK(message.find("model.safetensors") != std::string::npos);

  // A `latest` pointer to a missing checkpoint is an error too, not a silent fresh start.
  {
    std::ofstream out(fs::path(run) / "ckpt/latest", std::ios::trunc);
    out << "999\n";
  }
  CHECK(status_of([&] { Trainer t(config, run, 1); }, &message) != DN_OK);
  CHECK(message.find("999") != std::string::npos);
  fs::remove_all(run);
}

TEST_CASE("trainer: env.action_repeat sets the control steps per agent step of training, test and agent envs") {
  const std::string run = fresh_dir("repeat");
  Config config = debug_config();
  config.set("env.action_repeat=4");
  {
    Trainer t(config, run, 1);
    t.run(2000, {});
    CHECK(t.env_steps() == 2000);  // env steps count control steps: 500 agent steps of 4
    int frames = 0;
    const auto eval = t.evaluate(1, 7, dn::agent::ActionMode::Mean, [&](int, const uint8_t*) { ++frames; });
    CHECK(frames == 1 + 250);  // the reset frame and 1000 / 4 agent steps
    REQUIRE(eval.returns.size() == 1);
  }
  CHECK(dn::train::LoadedAgent::load(run)->env_info.action_repeat == 4);
  CHECK(read_bytes(fs::path(run) / "config.toml").find("env.action_repeat = 4") != std::string::npos);
  Config paper_repeat = debug_config();
  std::string message;
  CHECK(status_of([&] { Trainer t(paper_repeat, run, 1); }, &message) == DN_EINVAL);
  CHECK(message.find("env.action_repeat") != std::string::npos);
  CHECK(status_of([] { debug_config().set("env.action_repeat=-1"); }) == DN_EINVAL);
  // 0: the method's repeat for the env (the paper's 2 for the world models, CURL's 4 but on walker).
  Config method = debug_config();
  method.set("env.action_repeat=0");
  method.resolve_env_defaults();
  CHECK(method.get_int("env.action_repeat") == 2);
  Config curl_walker = debug_config();
  curl_walker.apply_model_variant("curl", "debug");
  curl_walker.set("env.id=walker_walk");
  curl_walker.resolve_env_defaults();
  CHECK(curl_walker.get_int("env.action_repeat") == 2);
  CHECK(curl_walker.get_int("train.iterations") == 50);  // one update per agent step: 100 / 2
  fs::remove_all(run);
}

TEST_CASE("trainer: train.episode_length cuts training episodes only; test episodes run the env's whole limit") {
  const std::string run = fresh_dir("episode_length");
  Config config = debug_config();
  config.set("train.episode_length=200");  // 100 agent steps at the action repeat 2
  Trainer t(config, run, 1);
  t.run(2000, {});
  CHECK(t.env_steps() == 2000);
  std::ifstream in(fs::path(run) / "metrics.jsonl");
  int episodes = 0;
  for (std::string line; std::getline(in, line);) {
    if (line.find("\"episode/return\"") == std::string::npos) continue;
    ++episodes;
    CHECK(line.find("\"episode/length\":100.0,") != std::string::npos);
  }
  CHECK(episodes == 10);  // 2000 env steps of 200-step episodes
  int frames = 0;
  t.evaluate(1, 7, dn::agent::ActionMode::Mean, [&](int, const uint8_t*) { ++frames; });
  CHECK(frames == 1 + 500);  // the reset frame and 1000 / 2 agent steps: the env's own time limit
  fs::remove_all(run);

  // A training episode must hold one chunk; the error names both keys.
  Config short_episodes = debug_config();
  short_episodes.set("train.episode_length=14");  // 7 agent steps < the debug chunk of 8
  std::string message;
  CHECK(status_of([&] { short_episodes.validate(); }, &message) == DN_EINVAL);
  CHECK(message.find("train.episode_length") != std::string::npos);
  CHECK(message.find("train.chunk_length") != std::string::npos);
  CHECK(status_of([] { debug_config().set("train.episode_length=-1"); }) == DN_EINVAL);
}

TEST_CASE("trainer: video-background runs log the per-region reconstruction error at their test rounds") {
  for (const char* id : {"reacher_easy_video_background", "reacher_easy", "reacher_easy_video_background_camera_jitter"}) {
    CAPTURE(id);
    Config config = debug_config();
    config.set(std::string("env.id=") + id);
    Trainer t(config, "", 1);
    double foreground = -1, background = -1, signal = -1, noise = -1;
    int rounds = 0;
    t.run(2000, [&](const dn::train::Metrics& m) {
      for (const auto& [key, value] : m) {
        if (key == "eval/return_mean") ++rounds;
        if (key == "eval/region_mse/foreground") foreground = value;
        if (key == "eval/region_mse/background") background = value;
        if (key == "eval/region_mse/signal_foreground") signal = value;
        if (key == "eval/region_mse/noise_background") noise = value;
      }
      return true;
    });
    CHECK(rounds >= 1);
    if (std::string(id) != "reacher_easy_video_background") {
      CHECK(foreground == -1);  // no twin differs (noiseless), or jitter moves every pixel: no region metrics
      continue;
    }
    // Squared errors on the [-0.5, 0.5] scale of 100 frames: positive, at most 1, for all four.
    for (double v : {foreground, background, signal, noise}) {
      CHECK(v > 0);
      CHECK(v < 1);
    }
  }
}

TEST_CASE("trainer: a fresh start drops the lines of a run killed before its first checkpoint") {
  const std::string run = fresh_dir("stale_metrics");
  fs::create_directories(run);
  {
    std::ofstream stale(fs::path(run) / "metrics.jsonl");
    stale << "{\"env_steps\":100.0,\"episode/return\":7.0}\n";  // a killed attempt's, with no checkpoint
  }
  {
    Trainer t(debug_config(), run, 1);
    CHECK_FALSE(t.resumed());
    CHECK(t.run(1000, {}));
  }
  const std::string metrics = read_bytes(fs::path(run) / "metrics.jsonl");
  CHECK(metrics.find("\"episode/return\":7.0") == std::string::npos);
  CHECK(metrics.find("\"env_steps\":1000.0") != std::string::npos);
  fs::remove_all(run);
}

TEST_CASE("trainer: a run directory in use by another trainer is refused") {
  const std::string run = fresh_dir("lock");
  const Config config = debug_config();
  {
    Trainer first(config, run, 1);
    std::string message;
    CHECK(status_of([&] { Trainer second(config, run, 1); }, &message) == DN_ESTATE);
    CHECK(message.find("in use") != std::string::npos);
  }
  Trainer again(config, run, 1);  // released with the first trainer
  CHECK_FALSE(again.resumed());
  fs::remove_all(run);
}

TEST_CASE("policy: lambda-returns match a hand computation") {
  // H = 4 imagined steps, 2 trajectories. R_3 = V_3; R_k = r_k + g ((1 - l) V_{k+1} + l R_{k+1}),
  // except R_2 = r_2 + g V_3 (the last target is the bootstrap value itself).
  const std::vector<float> r = {1, 0, 2, 1, -1, 3, 0.5f, 0};
  const std::vector<float> v = {0.3f, 0.1f, 1.0f, -2, 4, 0.5f, 2, 1};
  const double g = 0.9, l = 0.8;
  dn::nn::Tape tape;
  const auto out = dn::agent::lambda_returns(tape.constant(dn::nn::Shape{4, 2}, r), tape.constant(dn::nn::Shape{4, 2}, v), g, l);
  REQUIRE(out.shape() == dn::nn::Shape{3, 2});
  for (int b = 0; b < 2; ++b) {
    auto at = [&](const std::vector<float>& x, int k) { return static_cast<double>(x[k * 2 + b]); };
    const double R2 = at(r, 2) + g * at(v, 3);
    const double R1 = at(r, 1) + g * ((1 - l) * at(v, 2) + l * R2);
    const double R0 = at(r, 0) + g * ((1 - l) * at(v, 1) + l * R1);
    CHECK(out.data()[0 * 2 + b] == doctest::Approx(R0).epsilon(1e-6));
    CHECK(out.data()[1 * 2 + b] == doctest::Approx(R1).epsilon(1e-6));
    CHECK(out.data()[2 * 2 + b] == doctest::Approx(R2).epsilon(1e-6));
  }
}

TEST_CASE("policy: actor and value have the paper's sizes (algorithm.md §1.10)") {
  Config c = Config::preset("paper");
  dn::train::Networks nets(c, 6, 64);
  const auto& backprop = dynamic_cast<const dn::agent::DynamicsBackprop&>(*nets.policy);
  int64_t actor = 0, value = 0;
  for (auto* p : backprop.actor().parameters()) actor += p->value.numel();
  for (auto* p : backprop.value_net().parameters()) value += p->value.numel();
  CHECK(actor == 542412);  // 140 -> 4 x 400 ELU -> 2 x 6
  CHECK(value == 377601);  // 140 -> 3 x 400 ELU -> 1
}

TEST_CASE("policy: test action modes: mean is tanh of the actor's mean, sample_mode picks the most likely sample") {
  Config c = Config::preset("debug");
  dn::train::Networks nets(c, 2, 64);
  std::vector<uint8_t> frame(64 * 64 * 3);
  for (size_t i = 0; i < frame.size(); ++i) frame[i] = static_cast<uint8_t>(i * 37 % 251);
  auto act = [&](dn::agent::ActionMode mode, uint64_t seed, std::vector<float>& features) {
    dn::agent::ActingState s;
    s.reset(*nets.model);
    dn::nn::Tape tape;
    dn::Rng rng(seed);
    std::vector<float> a(2);
    dn::agent::act(*nets.model, *nets.policy, s, frame.data(), mode, 0.0, tape, rng, a.data());
    features = dn::agent::state_features(*nets.model, s, 0);
    return a;
  };
  std::vector<float> fx;
  const std::vector<float> mean_action = act(dn::agent::ActionMode::Mean, 5, fx);
  dn::nn::Tape tape;
  const auto d = nets.policy->action_distribution(tape.constant(dn::nn::Shape{1, static_cast<int64_t>(fx.size())}, fx));
  for (int i = 0; i < 2; ++i) CHECK(mean_action[i] == doctest::Approx(std::tanh(d.mean.data()[i])).epsilon(1e-6));
  // The best of 100 samples by tanh-Normal log-prob: with the initial std of 5 the density piles up
  // at the bounds, so this "mode" saturates while the mean action stays inside (why quick uses mean).
  std::vector<float> fm;
  const std::vector<float> mode_action = act(dn::agent::ActionMode::Mode, 5, fm);
  CHECK(fm == fx);  // the same posterior sample: the modes differ only after filtering
  for (int i = 0; i < 2; ++i) CHECK(std::fabs(mode_action[i]) > 0.99f);
  CHECK(dn::agent::test_action_mode("mean") == dn::agent::ActionMode::Mean);
  CHECK(dn::agent::test_action_mode("sample_mode") == dn::agent::ActionMode::Mode);
  CHECK(Config::preset("paper").get_string("test.policy") == "sample_mode");
  CHECK(Config::preset("quick").get_string("test.policy") == "mean");
}

TEST_CASE("policy: the entropy bonus pulls a saturated actor off the tanh bounds (policy.actor_entropy)") {
  // The actor starts with std 5: most tanh-Normal samples sit at the bounds (|a| near 1), where the
  // return's gradient vanishes. A dominant entropy weight must raise the entropy estimate and bring the
  // actions inside; without it the estimate is not computed at all.
  auto run = [](double eta, std::vector<dn::agent::PolicyTerms>& log) {
    Config c = Config::preset("debug");
    c.set("policy.actor_entropy", std::to_string(eta));
    c.set("policy.actor_lr", "0.001");
    dn::train::Networks nets(c, 2, 64);
    const int64_t n = 32, xf = nets.model->signal_size();
    std::vector<float> starts(static_cast<size_t>(n * xf));
    dn::Rng data(3);
    for (float& v : starts) v = static_cast<float>(data.uniform(-1, 1));
    dn::nn::Tape tape;
    dn::Rng rng(4);
    auto& backprop = dynamic_cast<dn::agent::DynamicsBackprop&>(*nets.policy);
    for (int i = 0; i < 60; ++i) log.push_back(backprop.update(tape, starts.data(), n, rng));
  };
  std::vector<dn::agent::PolicyTerms> with, without;
  run(1.0, with);
  run(0.0, without);
  CHECK(with.front().action_abs > 0.75);  // saturated at the start
  CHECK(with.back().action_abs < with.front().action_abs - 0.15);
  CHECK(with.back().entropy > with.front().entropy + 0.5);  // measured: -8.05 -> 0.75
  CHECK(with.back().actor_std < with.front().actor_std);  // std 5 saturates; the entropy peaks near std 1
  CHECK(without.back().entropy == 0.0);
  CHECK(without.back().action_abs > with.back().action_abs + 0.3);  // measured: 0.93 against 0.40
  CHECK(std::isfinite(with.back().actor_loss));
}
