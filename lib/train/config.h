// Training configuration: every hyperparameter is a dotted key ("model.kl.beta_y", "train.batch_size")
// with a type, a default from a preset, and a check. Resolution order: preset <- model variant <- TOML
// file <- `key=value` settings. Unknown keys and bad values are errors that name the key.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <variant>
#include <vector>

namespace dn::model {
struct FamilyConfig;
}
namespace dn::agent {
struct PolicyConfig;
}

namespace dn::train {

using ConfigValue = std::variant<int64_t, double, bool, std::string>;

class Config {
 public:
  // Presets: "paper" (the official defaults), "quick" (learning on reacher in about an hour on 2 cores),
  // "debug" (end to end in seconds). Throws DN_EINVAL naming the valid presets.
  static Config preset(const std::string& name);
  static std::vector<std::string> preset_names();

  // Model variants: "denoised" (x, y latents), "dreamer" (one x latent of 200/30, no y or z), "tia" (task
  // latent x, distractor latent y, no z; paper: the Denoised MDP paper's TIA widths), "state"
  // (state-space SAC; its sizes and schedule depend on the preset the config was made from: "paper",
  // "debug", or anything else for its default).
  void apply_model_variant(const std::string& variant, const std::string& preset = "");
  // A setting "key=value", the value parsed as the key's type. Throws DN_EINVAL naming the key.
  void set(const std::string& assignment);
  void set(const std::string& key, const std::string& value);
  // Merge a TOML file (nested tables or dotted keys). Throws DN_ENOTFOUND, DN_EFORMAT or DN_EINVAL.
  void merge_toml_file(const std::string& path);
  void merge_toml(const std::string& text, const std::string& source_name);

  int64_t get_int(const std::string& key) const;
  double get_float(const std::string& key) const;
  bool get_bool(const std::string& key) const;
  const std::string& get_string(const std::string& key) const;

  // Replace the per-env values by the ones for env.id: -1 KL weights ("the paper's choice for the env":
  // model.kl.alpha, beta_y, beta_z) by the paper's, throwing DN_EINVAL naming the key when the paper has none;
  // model.cnn_depth -1 and model.cnn_activation / model.cnn_norm "auto" by the conv nets for the env's
  // observations (16, elu, channel with a video background; else 8, relu, none).
  void resolve_env_defaults();
  // The network part of resolve_env_defaults alone (it never throws).
  void resolve_network_defaults();
  // Throws DN_EINVAL when a per-env network value is still unresolved (before networks are built from it).
  void require_resolved() const;
  static bool has_video_background(const std::string& env_id);
  // Cross-key checks (for example beta_free_nats_x <= beta_x). Throws DN_EINVAL naming the keys.
  void validate() const;

  // Resolved configuration as TOML, one dotted key per line, sorted: what RUN/config.toml holds.
  std::string to_toml() const;
  // Keys whose values differ, with both values, for the "checkpoint config differs" message.
  std::vector<std::string> differences(const Config& other) const;
  const std::map<std::string, ConfigValue>& values() const { return values_; }

 private:
  void assign(const std::string& key, const ConfigValue& value, const std::string& source);
  std::map<std::string, ConfigValue> values_;
};

// The run-level sections of a config as typed values, built once from it (run_settings): what the
// trainer, the episode runner, the region eval and loaded agents read.
struct RunSettings {
  struct Env {
    std::string id;
    int action_repeat = 2;
    int image_size = 0;  // 0: the env's own
  } env;
  struct Train {
    uint64_t seed = 0;
    int64_t prefill_steps = 0, interval = 0, iterations = 0, episode_length = 0;
    int batch_size = 0, chunk_length = 0, augment_shift = 0;
    double exploration_noise = 0;
  } train;
  struct Test {
    int64_t interval = 0;
    int episodes = 0;
    uint64_t seed = 0;
    std::string policy;  // test.policy: "sample_mode" or "mean"
  } test;
  int64_t checkpoint_interval = 0;
  std::string model_kind;  // model.kind
};
RunSettings run_settings(const Config& config);

// The typed settings of each component, built from a resolved config (the only readers of the model.*
// and policy.* keys): the world-model family for an env's action size and image size, and the policy
// learner. Throw DN_EINVAL when a per-env value is unresolved.
model::FamilyConfig family_config(const Config& config, int64_t action_dim, int image_size);
agent::PolicyConfig policy_config(const Config& config);

// The documentation of every key (key, type, paper default, meaning), for `denoise train --help-config`.
std::vector<std::vector<std::string>> config_reference();

}  // namespace dn::train
