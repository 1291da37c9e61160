// Small helpers shared by the CLI's subcommands. The CLI uses only the public C API.
#pragma once

#include <cstdint>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "denoise/denoise.h"

namespace dn::cli {

// A failed C call: carries the status and dn_last_error()'s message to main(), which prints one line.
struct CliError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

inline void check(dn_status status) {
  if (status != DN_OK) throw CliError(dn_last_error());
}

// An env handle that is destroyed on scope exit.
class Env {
 public:
  // action_repeat, image_size 0: the env's own.
  Env(const std::string& id, uint64_t seed, int32_t action_repeat = 0, int32_t image_size = 0) {
    dn_env_params params;
    dn_env_params_init(&params);
    params.action_repeat = action_repeat;
    params.image_size = image_size;
    check(dn_env_create_with_params(&env_, id.c_str(), seed, &params));
    info_.struct_size = sizeof info_;
    check(dn_env_get_info(env_, &info_));
  }
  ~Env() { dn_env_destroy(env_); }
  Env(const Env&) = delete;
  Env& operator=(const Env&) = delete;
  dn_env* get() const { return env_; }
  const dn_env_info& info() const { return info_; }
  size_t obs_size() const { return static_cast<size_t>(info_.obs_height) * info_.obs_width * info_.obs_channels; }

 private:
  dn_env* env_ = nullptr;
  dn_env_info info_{};
};

// Uniform actions in [-1, 1] from a seeded generator (std::mt19937_64 is specified bit-exactly).
class UniformActions {
 public:
  explicit UniformActions(uint64_t seed) : gen_(seed) {}
  void fill(std::vector<float>& action) {
    for (auto& a : action) a = static_cast<float>(static_cast<double>(gen_() >> 11) * 0x1.0p-53 * 2.0 - 1.0);
  }

 private:
  std::mt19937_64 gen_;
};

std::string json_escape(const std::string& s);

}  // namespace dn::cli
