#include "train/checkpoint.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "core/error.h"
#include "core/file_io.h"
#include "nn/safetensors.h"
#include "train/networks.h"

namespace dn::train {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

void fsync_path(const std::string& path, bool directory) {
  const int fd = ::open(path.c_str(), directory ? O_RDONLY | O_DIRECTORY : O_RDONLY);
  if (fd < 0) fail(DN_EIO, "cannot open " + path + " to sync it");
  const int rc = ::fsync(fd);
  ::close(fd);
  if (rc != 0) fail(DN_EIO, "fsync of " + path + " failed");
}

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(DN_ENOTFOUND, "cannot open " + path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

json words_to_json(const std::vector<uint64_t>& words) {
  json a = json::array();
  for (uint64_t w : words) a.push_back(std::to_string(w));  // as strings: JSON numbers lose 64-bit precision
  return a;
}

std::vector<uint64_t> words_from_json(const json& a, const std::string& what) {
  if (!a.is_array()) fail(DN_EFORMAT, "state.json: " + what + " is not an array");
  if (a.size() > 4096) fail(DN_EFORMAT, "state.json: " + what + " holds " + std::to_string(a.size()) + " words");
  std::vector<uint64_t> words;
  for (const auto& w : a) {
    if (!w.is_string()) fail(DN_EFORMAT, "state.json: " + what + " holds a non-string");
    const std::string& text = w.get_ref<const std::string&>();
    // Decimal digits only: std::stoull alone takes "-1" (wrapping it) and "12abc" (dropping the tail).
    const bool digits = !text.empty() && text.size() <= 20 &&
                        text.find_first_not_of("0123456789") == std::string::npos;
    errno = 0;
    const unsigned long long value = digits ? std::strtoull(text.c_str(), nullptr, 10) : 0;
    if (!digits || errno == ERANGE) fail(DN_EFORMAT, "state.json: " + what + " holds '" + text.substr(0, 40) + "', not a 64-bit word");
    words.push_back(value);
  }
  return words;
}

// Text for an error message: bytes outside printable ASCII as \xNN.
std::string printable(const std::string& text) {
  std::string out;
  for (unsigned char c : text) {
    if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
    } else {
      char hex[8];
      std::snprintf(hex, sizeof hex, "\\x%02x", c);
      out += hex;
    }
  }
  return out;
}

// A checkpoint directory's name: its env-step count in decimal (write_checkpoint), nothing else, so a
// damaged `latest` cannot point outside ckpt/.
bool is_checkpoint_name(const std::string& name) {
  return !name.empty() && name.size() <= 19 && name.find_first_not_of("0123456789") == std::string::npos;
}

}  // namespace

RunDirLock::RunDirLock(const std::string& run_dir) {
  const std::string path = (fs::path(run_dir) / "lock").string();
  fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) fail(DN_EIO, "cannot open " + path + ": " + std::strerror(errno));
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    ::close(fd_);
    fd_ = -1;
    fail(DN_ESTATE, "run directory " + run_dir + " is in use by another trainer (" + path + " is locked)");
  }
}

RunDirLock& RunDirLock::operator=(RunDirLock&& o) noexcept {
  if (this != &o) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = o.fd_;
    o.fd_ = -1;
  }
  return *this;
}

RunDirLock::~RunDirLock() {
  if (fd_ >= 0) ::close(fd_);
}

void write_file_atomic(const std::string& path, const std::string& content) {
  const std::string tmp = path + ".tmp";
  write_file(tmp, content);
  fsync_path(tmp, false);
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) fail(DN_EIO, "cannot rename " + tmp + " to " + path + ": " + ec.message());
  fsync_path(fs::path(path).parent_path().string(), true);
}

std::string latest_checkpoint(const std::string& run_dir) {
  const fs::path latest = fs::path(run_dir) / "ckpt" / "latest";
  std::error_code ec;
  if (!fs::exists(latest, ec)) return "";
  std::string name = read_text(latest.string());
  while (!name.empty() && (name.back() == '\n' || name.back() == ' ')) name.pop_back();
  if (!is_checkpoint_name(name))
    fail(DN_EFORMAT, latest.string() + " is damaged: it holds '" + printable(name.substr(0, 40)) +
                         "', not the name of a checkpoint (its env-step count)");
  const fs::path dir = fs::path(run_dir) / "ckpt" / name;
  if (!fs::is_directory(dir, ec))
    fail(DN_EFORMAT, latest.string() + " names checkpoint '" + name + "', which does not exist");
  return dir.string();
}

std::string resolve_checkpoint(const std::string& path) {
  std::error_code ec;
  if (fs::exists(fs::path(path) / "state.json", ec)) return path;
  if (fs::is_directory(path, ec)) {
    const std::string latest = latest_checkpoint(path);
    if (!latest.empty()) return latest;
    fail(DN_ENOTFOUND, "run directory " + path + " has no checkpoint yet (ckpt/latest is missing)");
  }
  fail(DN_ENOTFOUND, "no run directory or checkpoint at " + path);
}

void write_checkpoint(const std::string& run_dir, const Networks& nets, const Config& config, const CheckpointState& s) {
  const fs::path ckpt_root = fs::path(run_dir) / "ckpt";
  const std::string name = std::to_string(s.env_steps);
  const fs::path dir = ckpt_root / name, tmp = ckpt_root / (name + ".tmp");
  std::error_code ec;
  fs::remove_all(tmp, ec);
  fs::create_directories(tmp, ec);
  if (ec) fail(DN_EIO, "cannot create " + tmp.string() + ": " + ec.message());

  nn::save_safetensors((tmp / "model.safetensors").string(), nets.parameter_tensors(), {{"format", Networks::kModelFormat}});
  nn::TensorRefs moments;
  nn::Metadata opt_meta{{"format", Networks::kOptimFormat}};
  nets.export_optimizers(moments, opt_meta);
  nn::save_safetensors((tmp / "optim.safetensors").string(), moments, opt_meta);
  json state = {{"format", "denoise-state-1"},
                {"env_steps", s.env_steps},
                {"updates", s.updates},
                {"episodes", s.episodes},
                {"test_rounds", s.test_rounds},
                {"last_train", s.last_train},
                {"last_test", s.last_test},
                {"rng", words_to_json(s.rng_words)},
                {"env_random_state", words_to_json(s.env_random_state)},
                {"metrics_lines", s.metrics_lines}};
  if (s.processes != 1) {
    state["processes"] = s.processes;
    json ranks = json::array();
    for (const RankState& r : s.ranks)
      ranks.push_back({{"rng", words_to_json(r.rng_words)}, {"env_random_state", words_to_json(r.env_random_state)}});
    state["ranks"] = ranks;
  }
  write_file((tmp / "state.json").string(), state.dump(2) + "\n");
  write_file((tmp / "config.toml").string(), config.to_toml());
  for (const char* f : {"model.safetensors", "optim.safetensors", "state.json", "config.toml"}) fsync_path((tmp / f).string(), false);
  fs::remove_all(dir, ec);
  fs::rename(tmp, dir, ec);
  if (ec) fail(DN_EIO, "cannot rename " + tmp.string() + ": " + ec.message());
  fsync_path(ckpt_root.string(), true);
  write_file_atomic((ckpt_root / "latest").string(), name + "\n");
}

Config read_checkpoint_config(const std::string& dir) {
  Config c = Config::preset("paper");
  c.merge_toml_file((fs::path(dir) / "config.toml").string());
  // Keys added after the run was made are absent from its file; their per-env defaults resolve as the
  // run's own did (the file's keys are resolved already).
  c.resolve_env_defaults();
  return c;
}

void read_checkpoint_weights(const std::string& dir, Networks& nets) {
  nets.load_parameters(nn::load_safetensors((fs::path(dir) / "model.safetensors").string()));
}

namespace {
json read_state_json(const std::string& dir) {
  try {
    return json::parse(read_text((fs::path(dir) / "state.json").string()));
  } catch (const json::exception& e) {
    fail(DN_EFORMAT, "checkpoint " + dir + ": state.json is not valid JSON: " + e.what());
  }
}
}  // namespace

CheckpointState read_checkpoint_state(const std::string& dir) {
  const json state = read_state_json(dir);
  const std::string where = "checkpoint " + dir + ": ";
  if (!state.is_object()) fail(DN_EFORMAT, where + "state.json is not a JSON object");
  if (state.value("format", json()) != "denoise-state-1") fail(DN_EVERSION, where + "unknown state format");
  // A counter a trainer writes: an integer >= `least` (the "last" ones and metrics_lines are -1 for "never").
  auto count = [&](const char* key, int64_t least, bool optional = false) -> int64_t {
    const auto it = state.find(key);
    if (it == state.end()) {
      if (optional) return least;
      fail(DN_EFORMAT, where + "state.json has no " + key);
    }
    if (!it->is_number_integer() || (it->is_number_unsigned() && it->get<uint64_t>() > uint64_t{INT64_MAX}))
      fail(DN_EFORMAT, where + "state.json: " + key + " is not a 64-bit integer");
    const int64_t value = it->get<int64_t>();
    if (value < least) fail(DN_EFORMAT, where + "state.json: " + key + " is negative");
    return value;
  };
  CheckpointState s;
  s.env_steps = count("env_steps", 0);
  s.updates = count("updates", 0);
  s.episodes = count("episodes", 0);
  s.test_rounds = count("test_rounds", 0);
  s.last_train = count("last_train", -1);
  s.last_test = count("last_test", -1);
  s.metrics_lines = count("metrics_lines", -1, true);  // absent before 0.7
  s.processes = count("processes", 1, true);             // absent before 0.8 and in one-process runs
  if (s.processes < 1 || s.processes > 65536) fail(DN_EFORMAT, where + "state.json: processes is out of range");
  for (const auto& [key, words] : {std::pair{"rng", &s.rng_words}, std::pair{"env_random_state", &s.env_random_state}}) {
    const auto it = state.find(key);
    if (it == state.end()) fail(DN_EFORMAT, where + "state.json has no " + key);
    try {
      *words = words_from_json(*it, key);
    } catch (const Error& e) {
      fail(DN_EFORMAT, where + e.what());
    }
  }
  if (s.processes > 1) {
    const auto it = state.find("ranks");
    if (it == state.end() || !it->is_array() || static_cast<int64_t>(it->size()) != s.processes - 1)
      fail(DN_EFORMAT, where + "state.json: ranks does not hold the states of ranks 1 .. " + std::to_string(s.processes - 1));
    for (const json& r : *it) {
      if (!r.is_object() || !r.contains("rng") || !r.contains("env_random_state"))
        fail(DN_EFORMAT, where + "state.json: a rank's state has no rng or env_random_state");
      try {
        s.ranks.push_back({words_from_json(r["rng"], "rng"), words_from_json(r["env_random_state"], "env_random_state")});
      } catch (const Error& e) {
        fail(DN_EFORMAT, where + e.what());
      }
    }
  }
  return s;
}

int64_t read_checkpoint_env_steps(const std::string& dir) { return read_checkpoint_state(dir).env_steps; }

CheckpointState read_checkpoint(const std::string& dir, Networks& nets) {
  const CheckpointState s = read_checkpoint_state(dir);
  // Weights and moments are checked completely before anything is copied.
  const auto weights = nn::load_safetensors((fs::path(dir) / "model.safetensors").string());
  const auto moments = nn::load_safetensors((fs::path(dir) / "optim.safetensors").string());
  nets.load_parameters(weights);
  nets.import_optimizers(moments);
  return s;
}

std::string episode_path(const std::string& run_dir, int64_t index, int rank) {
  char name[48];
  std::snprintf(name, sizeof name, "episode-%06lld.safetensors", static_cast<long long>(index));
  const fs::path replay = fs::path(run_dir) / "replay";
  return (rank == 0 ? replay / name : replay / ("rank-" + std::to_string(rank)) / name).string();
}

void save_episode(const std::string& path, const ReplayBuffer::Episode& e, const envs::EnvInfo& info, bool states) {
  const int64_t n = e.size();
  const nn::Tensor actions(nn::Shape{n, info.action_dim}, e.actions);
  const nn::Tensor rewards(nn::Shape{n}, e.rewards);
  if (states) {  // the replay's records are float32 states
    std::vector<float> values(e.frames.size() / sizeof(float));
    std::memcpy(values.data(), e.frames.data(), values.size() * sizeof(float));
    const nn::Tensor state_tensor(nn::Shape{n, info.state_dim}, values);
    write_file_atomic(path, nn::encode_safetensors({{"actions", &actions}, {"rewards", &rewards}, {"states", &state_tensor}},
                                                   {{"format", "denoise-episode-1"}}, {}));
    return;
  }
  const nn::ByteTensor frames{nn::Shape{n, info.obs_height, info.obs_width, info.obs_channels}, e.frames};
  const std::string bytes = nn::encode_safetensors({{"actions", &actions}, {"rewards", &rewards}},
                                                   {{"format", "denoise-episode-1"}}, {{"frames", &frames}});
  write_file_atomic(path, bytes);
}

namespace {
// Actions and rewards of a stored episode are finite (the trainer never records anything else); a NaN
// in a damaged file would poison every model update that samples it.
void check_finite(const std::string& path, const char* what, const nn::Tensor& t) {
  for (int64_t i = 0; i < t.numel(); ++i)
    if (!std::isfinite(t.data()[i])) fail(DN_EFORMAT, path + ": " + what + " value " + std::to_string(i) + " is not finite");
}
}  // namespace

ReplayBuffer::Episode load_episode(const std::string& path, const envs::EnvInfo& info, bool states) {
  const nn::SafetensorsContent c = nn::load_safetensors(path);
  auto tensor = [&](const char* name) -> const nn::Tensor& {
    const auto it = c.tensors.find(name);
    if (it == c.tensors.end()) fail(DN_EFORMAT, path + ": no tensor '" + name + "'");
    return it->second;
  };
  if (states) {
    const nn::Tensor& s = tensor("states");
    const nn::Tensor& actions = tensor("actions");
    const nn::Tensor& rewards = tensor("rewards");
    const int64_t n = rewards.numel();
    if (!(s.shape() == nn::Shape{n, info.state_dim}) || !(actions.shape() == nn::Shape{n, info.action_dim}))
      fail(DN_EFORMAT, path + ": state, action and reward shapes do not match the env");
    check_finite(path, "state", s);
    check_finite(path, "action", actions);
    check_finite(path, "reward", rewards);
    ReplayBuffer::Episode e;
    e.frames.resize(static_cast<size_t>(s.numel()) * sizeof(float));
    std::memcpy(e.frames.data(), s.data(), e.frames.size());
    e.actions.assign(actions.data(), actions.data() + actions.numel());
    e.rewards.assign(rewards.data(), rewards.data() + n);
    return e;
  }
  const auto frames = c.byte_tensors.find("frames");
  if (frames == c.byte_tensors.end()) fail(DN_EFORMAT, path + ": no tensor 'frames'");
  const nn::Tensor& actions = tensor("actions");
  const nn::Tensor& rewards = tensor("rewards");
  const int64_t n = rewards.numel();
  if (!(frames->second.shape == nn::Shape{n, info.obs_height, info.obs_width, info.obs_channels}) ||
      !(actions.shape() == nn::Shape{n, info.action_dim}))
    fail(DN_EFORMAT, path + ": frame, action and reward shapes do not match the env");
  check_finite(path, "action", actions);
  check_finite(path, "reward", rewards);
  ReplayBuffer::Episode e;
  e.frames = frames->second.data;
  e.actions.assign(actions.data(), actions.data() + actions.numel());
  e.rewards.assign(rewards.data(), rewards.data() + n);
  return e;
}

std::string metrics_to_json(const Metrics& metrics) {
  nlohmann::ordered_json j = nlohmann::ordered_json::object();
  for (const auto& [name, value] : metrics) {
    if (std::isfinite(value))
      j[name] = value;
    else
      j[name] = nullptr;  // JSON has no NaN or infinity
  }
  return j.dump();
}

}  // namespace dn::train
