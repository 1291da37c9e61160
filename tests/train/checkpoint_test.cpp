// Checkpoint files read on resume, damaged the ways the fuzz targets found worth checking: a `latest`
// pointer that is not a checkpoint name, state.json counters and RNG words out of range, and replay
// episodes holding non-finite actions or rewards. Each is DN_EFORMAT with a message naming the problem.
#include <doctest/doctest.h>

#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>

#include "core/error.h"
#include "tests/common/status_of.h"
#include "train/checkpoint.h"

namespace {
namespace fs = std::filesystem;
using dn::test::status_of;

fs::path scratch_run(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("denoise-ckpt-test-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "ckpt" / "1200");
  return dir;
}

void write(const fs::path& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << bytes;
}

std::string state_json(const std::string& env_steps, const std::string& rng_word) {
  return R"({"format": "denoise-state-1", "env_steps": )" + env_steps +
         R"(, "updates": 3, "episodes": 2, "test_rounds": 1, "last_train": 1000, "last_test": -1, "rng": [")" +
         rng_word + R"(", "7"], "env_random_state": ["1"], "metrics_lines": 5})";
}
}  // namespace

TEST_CASE("checkpoint: ckpt/latest must hold a checkpoint name, so a damaged one cannot point outside ckpt/") {
  const fs::path run = scratch_run("latest");
  write(run / "ckpt" / "latest", "1200\n");
  CHECK(dn::train::latest_checkpoint(run.string()) == (run / "ckpt" / "1200").string());
  const std::string bads[] = {"..", "../ckpt/1200", "/tmp", "1200abc", "", "\n", std::string("12\x01\xff", 4), "-5"};
  for (const std::string& bad : bads) {
    INFO(bad);
    write(run / "ckpt" / "latest", bad);
    std::string message;
    CHECK(status_of([&] { (void)dn::train::latest_checkpoint(run.string()); }, &message) == DN_EFORMAT);
    CHECK(message.find("latest") != std::string::npos);
  }
  std::string message;
  write(run / "ckpt" / "latest", std::string("12\x01\xff", 4));
  status_of([&] { (void)dn::train::latest_checkpoint(run.string()); }, &message);
  CHECK(message.find("'12\\x01\\xff'") != std::string::npos);  // unprintable bytes shown, not passed through
  write(run / "ckpt" / "latest", "999\n");
  status_of([&] { (void)dn::train::latest_checkpoint(run.string()); }, &message);
  CHECK(message.find("'999', which does not exist") != std::string::npos);
  fs::remove_all(run);
}

TEST_CASE("checkpoint: state.json counters and RNG words are checked, not wrapped or cut") {
  const fs::path run = scratch_run("state");
  const std::string dir = (run / "ckpt" / "1200").string();
  write(run / "ckpt" / "1200" / "state.json", state_json("1200", "18446744073709551615"));
  const dn::train::CheckpointState s = dn::train::read_checkpoint_state(dir);
  CHECK(s.env_steps == 1200);
  CHECK(s.last_test == -1);
  CHECK(s.metrics_lines == 5);
  REQUIRE(s.rng_words.size() == 2);
  CHECK(s.rng_words[0] == std::numeric_limits<uint64_t>::max());
  CHECK(s.rng_words[1] == 7);
  const std::pair<std::string, std::string> bad[] = {
      {state_json("-1", "1"), "env_steps is negative"},
      {state_json("9223372036854775808", "1"), "env_steps"},  // 2^63 does not fit int64
      {state_json("1200", "-1"), "rng holds '-1'"},
      {state_json("1200", "12abc"), "rng holds '12abc'"},
      {state_json("1200", "18446744073709551616"), "not a 64-bit word"},
      {state_json("1200", ""), "rng holds ''"},
      {state_json("\"1200\"", "1"), "env_steps"},
      {"{\"format\": \"denoise-state-1\"", "not valid JSON"},
      {"[]", "state.json"},
  };
  for (const auto& [text, expected] : bad) {
    INFO(text);
    write(run / "ckpt" / "1200" / "state.json", text);
    std::string message;
    CHECK(status_of([&] { (void)dn::train::read_checkpoint_state(dir); }, &message) == DN_EFORMAT);
    CHECK(message.find(expected) != std::string::npos);
    CHECK(message.find(dir) != std::string::npos);
  }
  fs::remove_all(run);
}

TEST_CASE("checkpoint: a replay episode with a non-finite action or reward is refused") {
  const fs::path run = scratch_run("episode");
  const dn::envs::EnvInfo info{1, 2, 2, 3, 2, 0, 1000, 1, 0.02, 0.01};
  dn::train::ReplayBuffer::Episode e;
  e.frames.assign(3 * 2 * 2 * 3, 9);
  e.actions = {0.f, 0.5f, -0.5f};
  e.rewards = {0.f, 1.f, 0.25f};
  const std::string path = (run / "episode.safetensors").string();
  dn::train::save_episode(path, e, info);
  const auto loaded = dn::train::load_episode(path, info);
  CHECK(loaded.frames == e.frames);
  CHECK(loaded.rewards == e.rewards);
  for (const float v : {std::nanf(""), std::numeric_limits<float>::infinity()}) {
    auto bad = e;
    bad.rewards[2] = v;
    dn::train::save_episode(path, bad, info);
    std::string message;
    CHECK(status_of([&] { (void)dn::train::load_episode(path, info); }, &message) == DN_EFORMAT);
    CHECK(message.find("reward value 2 is not finite") != std::string::npos);
    bad = e;
    bad.actions[1] = v;
    dn::train::save_episode(path, bad, info);
    CHECK(status_of([&] { (void)dn::train::load_episode(path, info); }, &message) == DN_EFORMAT);
    CHECK(message.find("action value 1 is not finite") != std::string::npos);
  }
  // A state run's episode: float32 states stored as the replay's frames.
  dn::train::ReplayBuffer::Episode states;
  const float values[] = {1.f, 2.f, 3.f, std::nanf(""), 5.f, 6.f};
  states.frames.resize(sizeof values);
  std::memcpy(states.frames.data(), values, sizeof values);
  states.actions = {0.f, 1.f, 0.f};
  states.rewards = {0.f, 0.f, 0.f};
  const dn::envs::EnvInfo state_info{1, 2, 2, 3, 2, 0, 1000, 1, 0.02, 0.01};
  dn::train::save_episode(path, states, state_info, true);
  std::string message;
  CHECK(status_of([&] { (void)dn::train::load_episode(path, state_info, true); }, &message) == DN_EFORMAT);
  CHECK(message.find("state value 3 is not finite") != std::string::npos);
  fs::remove_all(run);
}
