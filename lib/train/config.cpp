#include "train/config.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <limits>
#include <sstream>
#include <toml++/toml.h>

#include "agent/actor_critic.h"
#include "core/error.h"
#include "model/family.h"

namespace dn::train {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

struct KeySpec {
  const char* key;
  ConfigValue paper;       // the official default (algorithm.md §0)
  const char* doc;
  double lo = -kInf, hi = kInf;                // numeric range, inclusive
  std::vector<std::string> choices = {};       // allowed strings
};

// Every key, with the Denoised MDP paper defaults. Types come from the default's type.
const std::vector<KeySpec>& schema() {
  static const std::vector<KeySpec> keys = {
      // World model (algorithm.md §1).
      {"model.x.belief_size", int64_t{120}, "GRU belief width of the signal latent x", 1, 4096},
      {"model.x.state_size", int64_t{20}, "stochastic state width of x", 1, 1024},
      {"model.y.belief_size", int64_t{120}, "belief width of the noise latent y (0 disables y)", 0, 4096},
      {"model.y.state_size", int64_t{20}, "state width of y (0 disables y)", 0, 1024},
      {"model.z.belief_size", int64_t{0}, "belief width of the latent z (Fig. 2c variant; 0 disables z)", 0, 4096},
      {"model.z.state_size", int64_t{0}, "state width of z (0 disables z)", 0, 1024},
      {"model.z.prior_uses_y", true, "the z prior also sees [h^y, s^y]"},
      {"model.embedding_size", int64_t{1024}, "encoder output width E", 1, 65536},
      {"model.cnn_depth", int64_t{32}, "channels of the first conv, doubled per layer; -1: per env (quick: 16 with a video background, else 8)", -1, 512},
      {"model.decoder_hidden", int64_t{1024}, "width of the decoder's first Linear", 1, 65536},
      {"model.cnn_activation", std::string("relu"),
       "activation of the conv encoder and decoder: relu (the paper's code), elu (DreamerV2's) or auto (elu with a "
       "video background, else relu)", -kInf, kInf, {"relu", "elu", "auto"}},
      {"model.cnn_norm", std::string("none"),
       "normalisation of the conv nets' hidden layers: none (the paper's code), channel (DreamerV3's LayerNorm over "
       "channels) or auto (channel with a video background, else none)", -kInf, kInf, {"none", "channel", "auto"}},
      {"model.reward_hidden", int64_t{400}, "hidden width of the reward heads", 1, 65536},
      {"model.reward_scale", 1.0, "weight of the reward log-likelihood in the world-model loss (1: the paper)", 0.0, 1e6},
      {"model.min_std", 0.1, "std = softplus(raw) + min_std for every latent Gaussian", 0.0, 10.0},
      {"model.kl.alpha", 1.0, "weight of all KL terms (-1: the paper's choice for the env: DMC 1, desk 2)", -1.0, kInf},
      {"model.kl.beta_x", 1.0, "weight of KL_x", 0.0, 1.0},
      {"model.kl.beta_y", 0.25, "weight of KL_y, the paper's beta (-1: the paper's choice for the env, its Table 11)", -1.0, 1.0},
      {"model.kl.beta_z", 0.25, "weight of KL_z (-1: as beta_y)", -1.0, 1.0},
      {"model.kl.free_nats_x", 3.0,
       "free nats of KL_x, per (t, b) (-1: per env: quick gives Denoised MDP 1 with a video background, else 3)",
       -1.0, kInf},
      {"model.kl.free_nats_y", 0.0, "free nats of KL_y", 0.0, kInf},
      {"model.kl.free_nats_z", 0.0, "free nats of KL_z", 0.0, kInf},
      {"model.kl.beta_free_nats_x", -1.0,
       "alternative free-nats strategy: the part of beta_x that gets free nats (-1: all of beta_x)", -1.0, 1.0},
      {"model.kl.balance", 0.0,
       "KL balancing (DreamerV2): the share of each KL's gradient that trains the prior toward the stop-gradient "
       "posterior; the rest trains the posterior (0: off, the paper's plain KL)", 0.0, 1.0},
      {"model.lr", 6e-4, "Adam learning rate of the world model", 0.0, 1.0},
      {"model.augment_shift", int64_t{0},
       "random-shift augmentation of the world model's training chunks: each moves by up to this many pixels, edges "
       "replicated (0: none, as the paper)", 0, 32},
      {"model.grad_clip", 100.0, "global L2 norm clip of the world-model gradients", 0.0, kInf},
      {"model.adam_eps", 1e-7, "Adam epsilon (all optimisers)", 0.0, 1.0},
      // TIA (model.kind = tia; tia.md §0, §5): the task latent is model.x, the distractor latent model.y.
      {"model.tia.free_nats", 3.0, "TIA: free nats of each branch's KL, clamping its batch mean", 0.0, kInf},
      {"model.tia.kl_scale", 1.0, "TIA: weight of the task KL", 0.0, kInf},
      {"model.tia.distractor_kl_scale", 1.0, "TIA: weight of the distractor KL", 0.0, kInf},
      {"model.tia.adversarial_scale", -1.0,
       "TIA: lambda_Radv, weight of the distractor's adversarial reward log-likelihood (-1: per env, DMC 20000, desk 25000)",
       -1.0, kInf},
      {"model.tia.distractor_recon_scale", -1.0,
       "TIA: lambda_Os, weight of the distractor-only reconstruction (-1: per env, DMC 1.5, desk 2)", -1.0, kInf},
      {"model.tia.reward_opt_iters", int64_t{20}, "TIA: Adam steps of the adversarial reward head per update", 0, 10000},
      {"model.tia.reward_lr", 6e-4, "TIA: learning rate of the adversarial reward head's Adam", 0.0, 1.0},
      // Policy learning by backpropagation through the x dynamics (§4a).
      {"policy.kind", std::string("backprop"),
       "the policy learner: backprop (through the learned dynamics, the paper's default) or sac (soft "
       "actor-critic on the posterior signal features, the paper's second learner); curl goes with model.kind = curl",
       -kInf, kInf, {"backprop", "sac", "curl", "dbc", "pisac"}},
      // The model-free pixel SAC core of CURL and DBC (baselines.md §3-4, agent/pixel_sac.h).
      {"policy.pixel.crop_size", int64_t{84}, "pixel SAC: random crops (training) and the centre crop (acting) of "
       "env.image_size (DBC: the whole image)", 8, 512},
      {"policy.pixel.frames", int64_t{3}, "pixel SAC: frames stacked per observation", 1, 16},
      {"policy.pixel.feature_dim", int64_t{50}, "pixel SAC: encoder features (after its LayerNorm)", 1, 4096},
      {"policy.pixel.conv_filters", int64_t{32}, "pixel SAC: filters of each encoder conv", 1, 1024},
      {"policy.pixel.conv_layers", int64_t{4}, "pixel SAC: encoder convs (the first with stride 2)", 1, 16},
      {"policy.pixel.hidden", int64_t{1024}, "pixel SAC: hidden width of the actor and Q nets (two layers each)", 1, 65536},
      {"policy.pixel.actor_lr", 1e-3, "pixel SAC: the actor's Adam learning rate", 0.0, 1.0},
      {"policy.pixel.critic_lr", 1e-3, "pixel SAC: the critic's (Q nets and encoder) Adam learning rate", 0.0, 1.0},
      {"policy.pixel.alpha_lr", 1e-4, "pixel SAC: the temperature's Adam learning rate (beta1 0.5)", 0.0, 1.0},
      {"policy.pixel.init_alpha", 0.1, "pixel SAC: initial temperature", 1e-12, kInf},
      {"policy.pixel.tau_q", 0.01, "pixel SAC: Polyak rate of the target Q nets", 0.0, 1.0},
      {"policy.pixel.tau_encoder", 0.05, "pixel SAC: Polyak rate of the target encoder", 0.0, 1.0},
      {"policy.pixel.update_interval", int64_t{2}, "pixel SAC: updates between actor, temperature and target steps", 1, 1000000},
      {"policy.curl.encoder_lr", 1e-3, "CURL: the contrastive Adams' learning rate (encoder and W)", 0.0, 1.0},
      {"policy.curl.double_step", true,
       "CURL: the official code's second Adam step of the encoder on the contrastive loss (its issues #20, #28)"},
      {"policy.dbc.encoder_lr", 1e-3, "DBC: the encoder's Adam learning rate on the bisimulation and model losses", 0.0, 1.0},
      {"policy.dbc.decoder_lr", 1e-3, "DBC: the transition and reward models' Adam learning rate", 0.0, 1.0},
      {"policy.dbc.decoder_weight_decay", 1e-7, "DBC: L2 weight decay of the transition and reward models' Adam", 0.0, 1.0},
      {"policy.dbc.bisim_coef", 0.5, "DBC: weight of the bisimulation loss against the model losses", 0.0, kInf},
      {"policy.dbc.transition_hidden", int64_t{512}, "DBC: hidden width of the transition and reward models", 1, 65536},
      {"policy.pisac.lr", 3e-4, "PI-SAC: every Adam's learning rate", 0.0, 1.0},
      {"policy.pisac.beta", 0.01, "PI-SAC: the CEB's beta (weight of its residual terms)", 0.0, kInf},
      {"policy.pisac.initial_feature_steps", int64_t{-1}, "PI-SAC: CEB-only updates before SAC starts (-1: the "
       "official per env, 5000 on reacher, else 10000)", -1, 100000000},
      {"policy.sac.lr", -1.0, "latent SAC: Adam learning rate of actor, Q nets and temperature (-1: the paper's for "
       "the env: 1e-4 on walker, else 3e-4)", -1.0, 1.0},
      {"policy.sac.grad_clip", -1.0, "latent SAC: global L2 norm clip of each of its three optimisers' gradients, 0 "
       "none (-1: the paper's for the env: 100 on walker, else none)", -1.0, kInf},
      {"policy.sac.q_hidden", int64_t{400}, "latent SAC: hidden width of each Q net", 1, 65536},
      {"policy.sac.q_layers", int64_t{3}, "latent SAC: hidden layers of each Q net (ELU)", 1, 64},
      {"policy.sac.tau", 0.005, "latent SAC: Polyak rate of the target Q nets (every update)", 0.0, 1.0},
      {"policy.sac.init_alpha", 1.0, "latent SAC: initial temperature (log alpha 0)", 1e-12, kInf},
      {"policy.sac.activation", std::string("elu"), "SAC: activation of actor and Q nets (elu: latent SAC; relu: state SAC)",
       -kInf, kInf, {"elu", "relu"}},
      {"policy.sac.actor", std::string("scaled"),
       "SAC: the actor's std, scaled (the world model's actor: softplus, init_std, mean_scale) or clipped_log_std "
       "(pytorch_sac: log std in [-5, 2])", -kInf, kInf, {"scaled", "clipped_log_std"}},
      {"policy.sac.init", std::string("torch"), "SAC: initial weights, torch (PyTorch's Linear default) or orthogonal "
       "(zero biases, pytorch_sac)", -kInf, kInf, {"torch", "orthogonal"}},
      {"policy.sac.target_update_interval", int64_t{1}, "SAC: updates between Polyak steps of the target Q nets", 1, 1000000},
      {"policy.sac.q_loss", std::string("half"), "SAC: 0.5 MSE per Q net (half, the official latent SAC) or the sum of "
       "the MSEs (sum, pytorch_sac)", -kInf, kInf, {"half", "sum"}},
      {"policy.sac.alpha_loss", std::string("log_alpha"), "SAC: temperature loss -log_alpha (log pi + H) (log_alpha, "
       "the official latent SAC) or alpha (-log pi - H) (alpha, pytorch_sac)", -kInf, kInf, {"log_alpha", "alpha"}},
      {"policy.sac.official_target_logprob", true,
       "latent SAC: the official code's target entropy term, log pi(a~ | s') of the current state's sample "
       "under the next state's policy; false: the textbook log pi(a' | s')"},
      {"policy.horizon", int64_t{15}, "imagination horizon", 2, 1000},
      {"policy.discount", 0.99, "discount gamma", 0.0, 1.0},
      {"policy.lambda", 0.95, "lambda of the lambda-return", 0.0, 1.0},
      {"policy.actor_lr", 8e-5, "Adam learning rate of the actor", 0.0, 1.0},
      {"policy.value_lr", 8e-5, "Adam learning rate of the value", 0.0, 1.0},
      {"policy.grad_clip", 100.0, "global L2 norm clip of actor and value gradients", 0.0, kInf},
      {"policy.hidden", int64_t{400}, "hidden width of actor and value", 1, 65536},
      {"policy.actor_layers", int64_t{4}, "hidden layers of the actor", 1, 64},
      {"policy.value_layers", int64_t{3}, "hidden layers of the value", 1, 64},
      {"policy.mean_scale", 5.0, "actor mean = mean_scale * tanh(m / mean_scale)", 1e-6, kInf},
      {"policy.init_std", 5.0, "actor std at a zero raw output", 1e-6, kInf},
      {"policy.min_std", 1e-4, "actor minimum std", 0.0, kInf},
      {"policy.actor_entropy", 0.0,
       "weight of the actor's entropy bonus, -mean(w (R - eta log pi)) (0: none, as the paper; DreamerV2 adds one)", 0.0,
       kInf},
      // Schedule, replay and exploration (§3).
      {"train.batch_size", int64_t{50}, "chunks per batch B", 1, 100000},
      {"train.chunk_length", int64_t{50}, "steps per chunk L", 2, 100000},
      {"train.interval", int64_t{1000}, "env steps between training rounds", 1, 1000000000},
      {"train.iterations", int64_t{100}, "gradient steps per training round (0: one per agent step of the round, "
       "train.interval / env.action_repeat)", 0, 1000000},
      {"train.prefill_steps", int64_t{5000}, "env steps of uniform random actions before training", 0, 1000000000},
      {"train.exploration_noise", 0.3, "std of the Gaussian noise added to training actions", 0.0, 10.0},
      {"train.episode_length", int64_t{0},
       "env steps per training episode (a shorter time limit: more initial states and targets per env step); 0: "
       "the env's own (1000), as the paper. Test episodes always run the env's own", 0, 1000000000},
      {"train.seed", int64_t{60912}, "root seed of the run (model init, replay, exploration, envs)", 0, 9.0e18},
      {"test.interval", int64_t{10000}, "env steps between test rounds", 1, 1000000000},
      {"test.episodes", int64_t{10}, "episodes per test round (each with its own seed)", 1, 100000},
      {"test.seed", int64_t{1841}, "root seed of the test envs", 0, 9.0e18},
      {"test.policy", std::string("sample_mode"),
       "test action: sample_mode (best of 100 tanh-Normal samples by log-prob, the reference code's) or mean "
       "(tanh of the mean)", -kInf, kInf, {"sample_mode", "mean"}},
      {"checkpoint.interval", int64_t{250000}, "env steps between checkpoints", 1, 1000000000},
      {"env.id", std::string("reacher_easy"), "environment id"},
      {"env.action_repeat", int64_t{2}, "control steps per agent step, rewards summed (2 in the paper for every env; 0: "
       "the method's for the env, CURL's 4, or 2 on walker)", 0, 1000},
      {"env.image_size", int64_t{0},
       "square observations of this many pixels, distractors included (0: the env's own, 64 for DMC, 96 for the "
       "desk; the pixel SAC baselines render 84 or 100)", 0, 512},
      {"model.kind", std::string("denoised"),
       "denoised (x and y latents), dreamer (one latent), tia (task and distractor latent MDPs, Fu et al. 2021) or "
       "state (no world model: the policy learns from the env's true state, the paper's upper bound), curl (no "
       "world model: SAC on a contrastive pixel encoder of stacked frames, Laskin et al. 2020) or dbc (SAC on a "
       "bisimulation-trained pixel encoder, Zhang et al. 2021) or pisac (SAC on a predictive-information pixel "
       "encoder, Lee et al. 2020, without augmentation)",
       -kInf, kInf, {"denoised", "dreamer", "tia", "state", "curl", "dbc", "pisac"}},
  };
  return keys;
}

const KeySpec& spec_of(const std::string& key) {
  for (const auto& s : schema())
    if (key == s.key) return s;
  std::string near;
  const std::string prefix = key.substr(0, key.find('.') + 1);
  for (const auto& s : schema())
    if (std::string(s.key).rfind(prefix, 0) == 0) near += (near.empty() ? "" : ", ") + std::string(s.key);
  fail(DN_EINVAL, "unknown config key '" + key + "'" + (near.empty() ? "" : "; keys in that section: " + near));
}

// Keys older runs wrote in their config.toml and that are gone: their value that is today's behaviour is
// skipped (so those runs still resume and evaluate); any other value is refused with the reason.
bool skip_retired_key(const std::string& key, const std::string& value, const std::string& where) {
  struct Retired {
    const char* key;
    const char* today;
    const char* why;
  };
  static const Retired retired[] = {
      {"nn.precision", "fp32", "bf16 products were removed: measured 1.33x faster on the paper updates, below the "
                               "1.5x that would justify them (README, Performance); every product is fp32"},
  };
  for (const auto& r : retired)
    if (key == r.key) {
      if (value == r.today) return true;
      fail(DN_EINVAL, "config key '" + key + "' = '" + value + "' (" + where + ") is no longer supported: " + r.why);
    }
  return false;
}

std::string type_name(const ConfigValue& v) {
  switch (v.index()) {
    case 0: return "integer";
    case 1: return "number";
    case 2: return "boolean";
    default: return "string";
  }
}

std::string format(const ConfigValue& v) {
  if (auto i = std::get_if<int64_t>(&v)) return std::to_string(*i);
  if (auto d = std::get_if<double>(&v)) {
    std::ostringstream os;
    os.precision(17);
    os << *d;
    std::string s = os.str();
    if (s.find_first_of(".eEn") == std::string::npos) s += ".0";  // keep TOML floats floats
    return s;
  }
  if (auto b = std::get_if<bool>(&v)) return *b ? "true" : "false";
  std::string quoted = "\"";
  for (const char c : std::get<std::string>(v)) {
    if (c == '"' || c == '\\') quoted += '\\';
    quoted += c;
  }
  return quoted + "\"";
}

ConfigValue parse_as(const ConfigValue& type, const std::string& key, const std::string& text) {
  auto bad = [&]() -> ConfigValue {
    fail(DN_EINVAL, "config key '" + key + "' expects " + type_name(type) + ", got '" + text + "'");
  };
  try {
    size_t used = 0;
    switch (type.index()) {
      case 0: {
        const long long v = std::stoll(text, &used);
        return used == text.size() ? ConfigValue{int64_t{v}} : bad();
      }
      case 1: {
        const double v = std::stod(text, &used);
        return used == text.size() ? ConfigValue{v} : bad();
      }
      case 2:
        if (text == "true" || text == "1") return true;
        if (text == "false" || text == "0") return false;
        return bad();
      default: return text;
    }
  } catch (const std::logic_error&) {
    return bad();
  }
}

void flatten(const toml::table& table, const std::string& prefix, std::vector<std::pair<std::string, const toml::node*>>& out) {
  for (const auto& [k, node] : table) {
    const std::string key = prefix + std::string(k.str());
    if (const auto* sub = node.as_table())
      flatten(*sub, key + ".", out);
    else
      out.emplace_back(key, &node);
  }
}

}  // namespace

std::vector<std::string> Config::preset_names() { return {"paper", "quick", "debug"}; }

Config Config::preset(const std::string& name) {
  Config c;
  for (const auto& s : schema()) c.values_[s.key] = s.paper;
  if (name == "paper") return c;
  if (name == "quick") {
    // About an hour per 100k env steps on 2 cores, spent on more updates of smaller networks. At the
    // paper's widths that hour buys about 2000 updates of 16 x 32 (1.5 s each), the actor settles on one
    // constant action at the tanh bound and no run beat the constant-spin ceiling (eval max <= 467). Here:
    // conv depth 8 (embedding 256), decoder 256 and reward heads 200 wide, actor and value 100 wide, the
    // same x/y latents; 60 updates of 16 x 32 per 1000 env steps (about 5700 per 100k, 0.47 s each
    // measured), and an entropy bonus of 0.01 on the imagined actions. Training episodes of 100 env steps
    // (tests keep 1000): ten times the initial poses and targets per env step. Measured on reacher_easy
    // at 100k env steps, mean of 100 test episodes (random 64.5): 1000-step training episodes 138.7 and
    // 159.4 (seeds 1, 2), 200 steps 250.2 and 233.0, 100 steps 281.9. README, "Status of learning".
    // Conv nets per env: with a video background the quick nets learn the arm only with ELU, the channel
    // LayerNorm and depth 16 (README, "Noisy observations": probe R^2 of the agent state from x 0.62 at
    // 100k env steps, against 0.40 at depth 8 and 0.16 with the plain nets); noiseless envs keep the nets
    // their measured returns were made with (depth 8, ReLU, no norm).
    c.values_["model.cnn_depth"] = int64_t{-1};
    c.values_["model.cnn_activation"] = std::string("auto");
    c.values_["model.cnn_norm"] = std::string("auto");
    // x's free nats per env: 1 for Denoised MDP with a video background, where 3 free nats let x hold the
    // background's brightness before the arm and the seed decided which latent took the agent (README,
    // "Noisy observations": seeds 1 and 2 with 1 free nat put the agent in x and the video in y); the
    // official 3 otherwise, and for Dreamer always (its own baseline setting).
    c.values_["model.kl.free_nats_x"] = -1.0;
    c.values_["model.embedding_size"] = int64_t{256};
    c.values_["model.decoder_hidden"] = int64_t{256};
    c.values_["model.reward_hidden"] = int64_t{200};
    c.values_["policy.hidden"] = int64_t{100};
    c.values_["policy.sac.q_hidden"] = int64_t{100};
    c.values_["policy.actor_entropy"] = 0.01;
    c.values_["train.batch_size"] = int64_t{16};
    c.values_["train.chunk_length"] = int64_t{32};
    c.values_["train.prefill_steps"] = int64_t{5000};
    c.values_["train.interval"] = int64_t{1000};
    c.values_["train.iterations"] = int64_t{60};
    c.values_["train.episode_length"] = int64_t{100};
    c.values_["test.interval"] = int64_t{10000};
    c.values_["test.episodes"] = int64_t{10};
    c.values_["test.policy"] = std::string("mean");
    c.values_["checkpoint.interval"] = int64_t{10000};
    // The paper's per-environment KL weights (Table 11): beta 1 on noiseless envs. With the official
    // default 0.25 a noiseless reacher puts its target (static, not controllable) into y, where KL is
    // cheaper; r_x(x) + r_y(y) cannot then express "finger near target" and the policy, which sees x
    // only, plays blind (measured: eval stayed at the random policy's level to 58k env steps).
    c.values_["model.kl.alpha"] = -1.0;
    c.values_["model.kl.beta_y"] = -1.0;
    c.values_["model.kl.beta_z"] = -1.0;
    return c;
  }
  if (name == "debug") {
    // Tiny networks and a tiny schedule: trains, tests and checkpoints end to end in seconds.
    c.values_["model.x.belief_size"] = int64_t{16};
    c.values_["model.x.state_size"] = int64_t{4};
    c.values_["model.y.belief_size"] = int64_t{16};
    c.values_["model.y.state_size"] = int64_t{4};
    c.values_["model.embedding_size"] = int64_t{32};
    c.values_["model.cnn_depth"] = int64_t{4};
    c.values_["model.decoder_hidden"] = int64_t{32};
    c.values_["model.reward_hidden"] = int64_t{32};
    c.values_["policy.hidden"] = int64_t{32};
    c.values_["policy.sac.q_hidden"] = int64_t{32};
    c.values_["policy.horizon"] = int64_t{5};
    c.values_["train.batch_size"] = int64_t{4};
    c.values_["train.chunk_length"] = int64_t{8};
    c.values_["train.prefill_steps"] = int64_t{1000};
    c.values_["train.interval"] = int64_t{500};
    c.values_["train.iterations"] = int64_t{3};
    c.values_["test.interval"] = int64_t{1000};
    c.values_["test.episodes"] = int64_t{1};
    c.values_["checkpoint.interval"] = int64_t{1000};
    return c;
  }
  std::string valid;
  for (const auto& p : preset_names()) valid += (valid.empty() ? "" : ", ") + p;
  fail(DN_EINVAL, "unknown preset '" + name + "'; valid presets: " + valid);
}

void Config::apply_model_variant(const std::string& variant, const std::string& preset) {
  if (variant == "denoised") {
    assign("model.kind", std::string("denoised"), "--model");
    return;
  }
  if (variant == "dreamer") {
    // Dreamer's RSSM: deter 200, stoch 30, no y or z (algorithm.md §1.11). The debug preset keeps its
    // small widths, scaled the same way.
    const bool tiny = get_int("model.x.belief_size") < 100;
    assign("model.kind", std::string("dreamer"), "--model");
    assign("model.x.belief_size", int64_t{tiny ? 24 : 200}, "--model");
    assign("model.x.state_size", int64_t{tiny ? 6 : 30}, "--model");
    for (const char* k : {"model.y.belief_size", "model.y.state_size", "model.z.belief_size", "model.z.state_size"})
      assign(k, int64_t{0}, "--model");
    return;
  }
  if (variant == "tia") {
    // TIA's task (x) and distractor (y) RSSMs. `paper`: the Denoised MDP paper's TIA sizes (its §9.2 table:
    // (120+20) x 2, encoder output and decoder width m = 490, conv width k = 24; 7,475,567 parameters
    // on reacher with the actor and value nets). quick and debug keep their widths, now per branch.
    assign("model.kind", std::string("tia"), "--model");
    for (const char* k : {"model.z.belief_size", "model.z.state_size"}) assign(k, int64_t{0}, "--model");
    if (preset == "paper") {
      assign("model.embedding_size", int64_t{490}, "--model tia");
      assign("model.decoder_hidden", int64_t{490}, "--model tia");
      assign("model.cnn_depth", int64_t{24}, "--model tia");
    }
    return;
  }
  if (variant == "state") {
    // State-space SAC, the paper's upper bound (baselines.md §2): no pixels and no world model, SAC on
    // the env's true state with the env's reward. `paper`: pytorch_sac's column (2 x 1024 ReLU, batch
    // 1024, lr 1e-4, initial temperature 0.1, targets every 2 updates, orthogonal init); the default
    // (quick): Haarnoja et al.'s 2 x 256, batch 256, lr 3e-4; debug: tiny. Both: the clipped-log-std
    // actor, action repeat 1, 5000 uniform seed steps, one update per env step (50 every 50 steps),
    // evaluation with the mean action every 10k steps.
    const bool paper = preset == "paper", tiny = preset == "debug";
    const int64_t width = paper ? 1024 : tiny ? 32 : 256;
    auto set = [&](const char* key, const ConfigValue& v) { assign(key, v, "--model state"); };
    set("model.kind", std::string("state"));
    set("policy.kind", std::string("sac"));
    set("policy.hidden", width);
    set("policy.actor_layers", int64_t{2});
    set("policy.sac.q_hidden", width);
    set("policy.sac.q_layers", int64_t{2});
    set("policy.sac.activation", std::string("relu"));
    set("policy.sac.actor", std::string("clipped_log_std"));
    set("policy.sac.init", std::string(paper ? "orthogonal" : "torch"));
    set("policy.sac.lr", paper ? 1e-4 : 3e-4);
    set("policy.sac.grad_clip", 0.0);
    set("policy.sac.init_alpha", paper ? 0.1 : 1.0);
    set("policy.sac.target_update_interval", int64_t{paper ? 2 : 1});
    set("policy.sac.q_loss", std::string("sum"));
    set("policy.sac.alpha_loss", std::string("alpha"));
    set("policy.sac.official_target_logprob", false);
    set("env.action_repeat", int64_t{1});
    set("train.batch_size", int64_t{paper ? 1024 : tiny ? 32 : 256});
    set("train.chunk_length", int64_t{2});  // one transition per sampled chunk
    set("train.prefill_steps", int64_t{tiny ? 500 : 5000});
    set("train.interval", int64_t{tiny ? 10 : 50});
    set("train.iterations", int64_t{tiny ? 10 : 50});
    set("train.exploration_noise", 0.0);  // SAC explores with its own policy samples
    set("test.interval", int64_t{tiny ? 500 : 10000});
    set("test.episodes", int64_t{tiny ? 1 : 10});
    set("test.policy", std::string("mean"));
    set("checkpoint.interval", int64_t{tiny ? 500 : 10000});
    return;
  }
  if (variant == "curl" || variant == "dbc" || variant == "pisac") {
    // The model-free pixel baselines (baselines.md §3-5): no world model; renders of 3 stacked frames at the
    // method's size (CURL 100, cropped to 84; DBC and PI-SAC 84); action repeat 2 for DBC, 0 for the others
    // (resolved per env: 4, 2 on walker); one update per agent step (train.iterations 0) after 1000 random
    // agent steps; SAC's own exploration; a test round of 10 mean-action episodes every 10k env steps (paper
    // CURL: every 10k agent steps). paper: the official sizes (batch CURL 512, DBC 128 as its run_local,
    // PI-SAC 256; hidden 1024, PI-SAC 256, 32 conv filters); quick: 16 conv filters (Denoised MDP's quick conv
    // width for video backgrounds), hidden 256, an eighth of the official batch but at least 32 (CURL 64, DBC
    // and PI-SAC 32), so that a 100k-step run fits in one sitting on one core: with 32 filters and batch 64
    // one took 3.3-3.7 h (DBC, twice the updates, about 10); one update on one thread beside other work went
    // CURL 660 -> 214 ms, DBC 706 -> 136, PI-SAC 851 -> 188 (README); debug: 24-pixel renders, tiny nets.
    const bool paper = preset == "paper", tiny = preset == "debug";
    const bool curl = variant == "curl", dbc = variant == "dbc", pisac = variant == "pisac";
    const std::string source = "--model " + variant;
    const auto set = [&](const char* key, const ConfigValue& v) { assign(key, v, source); };
    set("model.kind", variant);
    set("policy.kind", variant);
    set("env.image_size", int64_t{tiny ? 24 : curl ? 100 : 84});
    set("env.action_repeat", int64_t{dbc ? 2 : 0});
    set("policy.pixel.crop_size", int64_t{curl ? (tiny ? 20 : 84) : tiny ? 24 : 84});
    set("policy.pixel.hidden", int64_t{paper && !pisac ? 1024 : tiny ? 16 : 256});
    if (!paper && !tiny) set("policy.pixel.conv_filters", int64_t{16});
    if (tiny) {
      set("policy.pixel.conv_filters", int64_t{4});
      set("policy.pixel.conv_layers", int64_t{2});
      set("policy.pixel.feature_dim", int64_t{6});
      set("policy.dbc.transition_hidden", int64_t{16});
    }
    if (pisac && !paper) set("policy.pisac.initial_feature_steps", int64_t{tiny ? 10 : 1000});
    set("train.batch_size", int64_t{paper ? (curl ? 512 : dbc ? 128 : 256) : tiny ? 4 : curl ? 64 : 32});
    set("train.chunk_length", int64_t{pisac ? 5 : 2});  // a window of 5 agent steps (PI-SAC) or a transition
    set("train.prefill_steps", int64_t{tiny ? 200 : dbc ? 2000 : 4000});
    set("train.interval", int64_t{tiny ? 100 : 200});
    set("train.iterations", int64_t{0});  // one update per agent step
    set("train.exploration_noise", 0.0);  // SAC explores with its own policy samples
    set("train.episode_length", int64_t{0});
    set("test.interval", int64_t{paper && curl ? 40000 : tiny ? 500 : 10000});
    set("test.episodes", int64_t{tiny ? 1 : 10});
    set("test.policy", std::string("mean"));
    set("checkpoint.interval", int64_t{tiny ? 500 : 10000});
    return;
  }
  fail(DN_EINVAL, "unknown model '" + variant + "'; valid models: denoised, dreamer, tia, state, curl, dbc, pisac");
}

void Config::assign(const std::string& key, const ConfigValue& value, const std::string& source) {
  const KeySpec& s = spec_of(key);
  ConfigValue v = value;
  if (v.index() != s.paper.index()) {
    if (v.index() == 0 && s.paper.index() == 1)
      v = static_cast<double>(std::get<int64_t>(v));  // an integer where a number is expected is fine
    else
      fail(DN_EINVAL, "config key '" + key + "' expects " + type_name(s.paper) + ", got " + type_name(v) + " (" + source + ")");
  }
  if (std::holds_alternative<int64_t>(v) || std::holds_alternative<double>(v)) {
    const double numeric = std::holds_alternative<int64_t>(v) ? static_cast<double>(std::get<int64_t>(v)) : std::get<double>(v);
    if (!(numeric >= s.lo && numeric <= s.hi))  // NaN fails too
      fail(DN_EINVAL, "config key '" + key + "' = " + format(v) + " is outside [" + format(ConfigValue{s.lo}) + ", " +
                          format(ConfigValue{s.hi}) + "] (" + source + ")");
  }
  if (!s.choices.empty()) {
    const auto& text = std::get<std::string>(v);
    bool ok = false;
    std::string list;
    for (const auto& c : s.choices) {
      ok = ok || c == text;
      list += (list.empty() ? "" : ", ") + c;
    }
    if (!ok) fail(DN_EINVAL, "config key '" + key + "' = '" + text + "' is not one of: " + list + " (" + source + ")");
  }
  values_[key] = v;
}

void Config::set(const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    fail(DN_EINVAL, "setting '" + assignment + "' is not of the form key=value");
  set(assignment.substr(0, eq), assignment.substr(eq + 1));
}

void Config::set(const std::string& key, const std::string& value) {
  assign(key, parse_as(spec_of(key).paper, key, value), "--set " + key);
}

void Config::merge_toml_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(DN_ENOTFOUND, "cannot open config file " + path);
  std::stringstream text;
  text << in.rdbuf();
  merge_toml(text.str(), path);
}

namespace {

// Debian's toml++ (3.x) reaches __builtin_unreachable() (undefined behaviour) in its whitespace test
// (is_non_ascii_horizontal_whitespace) for code points U+00A1..U+0499, which it applies to bare text, to
// the characters it records while parsing a value and after backslashes in multi-line strings (the
// fuzzer found both: U+0356 in a bare key, then inside quotes it had tokenised differently). So toml++
// only ever sees ASCII: non-ASCII inside basic strings becomes \uXXXX escapes (the same string after
// parsing), inside comments it is dropped, and anywhere else (bare text, literal strings) it is refused.
// Whatever a malformed input makes of the quoting, the text handed on holds no byte above 0x7F.
std::string ascii_toml(const std::string& text, const std::string& source_name) {
  int64_t line = 1, column = 0;
  const auto refuse = [&](const std::string& what) {
    fail(DN_EFORMAT, "TOML syntax error: " + source_name + ":" + std::to_string(line) + ":" + std::to_string(column) +
                         ": " + what);
  };
  // The code point starting at text[i] (UTF-8), its length in `length`.
  const auto decode = [&](size_t i, size_t& length) -> char32_t {
    const auto byte = [&](size_t k) { return static_cast<unsigned char>(text[k]); };
    const unsigned char lead = byte(i);
    length = lead >= 0xF0 ? 4 : lead >= 0xE0 ? 3 : lead >= 0xC0 ? 2 : 0;
    if (length == 0 || lead >= 0xF8 || i + length > text.size()) refuse("the text is not valid UTF-8");
    char32_t cp = lead & (0x7F >> length);
    for (size_t k = 1; k < length; ++k) {
      if ((byte(i + k) & 0xC0) != 0x80) refuse("the text is not valid UTF-8");
      cp = (cp << 6) | (byte(i + k) & 0x3F);
    }
    static constexpr char32_t kLeast[5] = {0, 0, 0x80, 0x800, 0x10000};
    if (cp < kLeast[length] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) refuse("the text is not valid UTF-8");
    return cp;
  };
  enum { plain, comment, basic, literal, multi_basic, multi_literal } state = plain;
  std::string out;
  out.reserve(text.size());
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    const auto run_of = [&](char q) {  // quotes starting at i
      size_t n = 0;
      while (i + n < text.size() && text[i + n] == q) ++n;
      return n;
    };
    ++column;
    if (c == '\n') {
      ++line, column = 0;
      if (state == comment || state == basic || state == literal) state = plain;  // single-line forms end
      out += c;
      continue;
    }
    if (static_cast<unsigned char>(c) >= 0x80) {
      size_t length = 0;
      const char32_t cp = decode(i, length);
      if (state == plain) refuse("a non-ASCII character outside a string or comment");
      if (state == literal || state == multi_literal)
        refuse("a non-ASCII character in a literal ('...') string; write it in a basic (\"...\") string");
      if (state == basic || state == multi_basic) {
        char escape[16];
        std::snprintf(escape, sizeof escape, cp > 0xFFFF ? "\\U%08X" : "\\u%04X", static_cast<unsigned>(cp));
        out += escape;
      }  // in a comment: dropped
      i += length - 1;
      continue;
    }
    switch (state) {
      case plain:
        if (c == '#') {
          state = comment;
        } else if (c == '"' || c == '\'') {
          const size_t n = run_of(c);
          if (n >= 3) {
            state = c == '"' ? multi_basic : multi_literal;
            out.append(3, c), i += 2, column += 2;
            continue;
          }
          state = c == '"' ? basic : literal;
        }
        break;
      case comment:
        break;
      case basic:
      case multi_basic:
        if (c == '\\' && i + 1 < text.size()) {  // an escape: the next character cannot end the string
          if (static_cast<unsigned char>(text[i + 1]) >= 0x80) ++column, refuse("a backslash before a non-ASCII character");
          out += c, out += text[i + 1], ++i, ++column;
          continue;
        }
        if (state == basic && c == '"') state = plain;
        if (state == multi_basic && c == '"' && run_of('"') >= 3) {  // up to 2 quotes before the closing 3 are content
          const size_t n = std::min<size_t>(run_of('"'), 5);
          out.append(n, '"'), i += n - 1, column += static_cast<int64_t>(n) - 1;
          state = plain;
          continue;
        }
        break;
      case literal:
        if (c == '\'') state = plain;
        break;
      case multi_literal:
        if (c == '\'' && run_of('\'') >= 3) {
          const size_t n = std::min<size_t>(run_of('\''), 5);
          out.append(n, '\''), i += n - 1, column += static_cast<int64_t>(n) - 1;
          state = plain;
          continue;
        }
        break;
    }
    out += c;
  }
  return out;
}

}  // namespace

void Config::merge_toml(const std::string& text, const std::string& source_name) {
  const std::string ascii = ascii_toml(text, source_name);
  toml::table table;
  try {
    table = toml::parse(ascii, source_name);
  } catch (const toml::parse_error& e) {
    std::ostringstream os;
    os << source_name << ":" << e.source().begin.line << ":" << e.source().begin.column << ": " << e.description();
    fail(DN_EFORMAT, "TOML syntax error: " + os.str());
  }
  std::vector<std::pair<std::string, const toml::node*>> entries;
  flatten(table, "", entries);
  for (const auto& [key, node] : entries) {
    const std::string where = source_name + ", key " + key;
    if (skip_retired_key(key, node->value<std::string>().value_or(""), where)) continue;
    if (auto i = node->value<int64_t>(); i && node->is_integer())
      assign(key, *i, where);
    else if (auto d = node->value<double>(); d && node->is_floating_point())
      assign(key, *d, where);
    else if (auto b = node->value<bool>())
      assign(key, *b, where);
    else if (auto s = node->value<std::string>())
      assign(key, *s, where);
    else
      fail(DN_EINVAL, "config key '" + key + "' in " + source_name + " has an unsupported TOML type (arrays, dates)");
  }
}

int64_t Config::get_int(const std::string& key) const {
  const auto it = values_.find(key);
  if (it == values_.end() || !std::holds_alternative<int64_t>(it->second)) fail(DN_EINTERNAL, "no integer config key " + key);
  return std::get<int64_t>(it->second);
}

double Config::get_float(const std::string& key) const {
  const auto it = values_.find(key);
  if (it == values_.end() || !std::holds_alternative<double>(it->second)) fail(DN_EINTERNAL, "no number config key " + key);
  return std::get<double>(it->second);
}

bool Config::get_bool(const std::string& key) const {
  const auto it = values_.find(key);
  if (it == values_.end() || !std::holds_alternative<bool>(it->second)) fail(DN_EINTERNAL, "no boolean config key " + key);
  return std::get<bool>(it->second);
}

const std::string& Config::get_string(const std::string& key) const {
  const auto it = values_.find(key);
  if (it == values_.end() || !std::holds_alternative<std::string>(it->second)) fail(DN_EINTERNAL, "no string config key " + key);
  return std::get<std::string>(it->second);
}

namespace {

// The paper's beta (its Table 11 for policy learning by backpropagation through the dynamics, the
// "dmc-beta" table for latent SAC, baselines.md §1.3), and alpha (§B: 1 for DMC, 2 for RoboDesk, which
// has about twice the pixels). -1 when the env is not in the table.
struct PaperKl {
  double alpha = -1, beta = -1;
};

PaperKl paper_kl(const std::string& env_id, bool sac) {
  struct Row {
    const char* task;
    double noiseless, video, noisy_sensor, camera_jitter;
  };
  static const Row backprop_rows[] = {{"cheetah_run", 1, 0.125, 0.25, 0.25},
                                      {"walker_walk", 1, 0.25, 0.25, 0.5},
                                      {"reacher_easy", 1, 0.25, 0.25, 0.25}};
  static const Row sac_rows[] = {{"cheetah_run", 1, 0.125, 0.125, 0.25},
                                 {"walker_walk", 1, 0.25, 0.125, 0.5},
                                 {"reacher_easy", 1, 0.125, 0.25, 0.25}};
  for (const Row& r : sac ? sac_rows : backprop_rows) {
    const std::string task = r.task;
    if (env_id == task || env_id == task + "_noiseless") return {1, r.noiseless};
    if (env_id == task + "_video_background") return {1, r.video};
    if (env_id == task + "_video_background_noisy_sensor") return {1, r.noisy_sensor};
    if (env_id == task + "_video_background_camera_jitter") return {1, r.camera_jitter};
  }
  // RoboDesk (the paper ran it with backprop only): alpha 2 and beta 0.125 (§B); without its
  // distractors, beta 1 as on every noiseless env.
  if (env_id == "desk_tv_green_hue_noisy") return {2, 0.125};
  if (env_id == "desk_tv_green_hue_noiseless") return {2, 1};
  return {};
}

}  // namespace

void Config::resolve_env_defaults() {
  const std::string& env = get_string("env.id");
  const PaperKl kl = paper_kl(env, get_string("policy.kind") == "sac");
  auto resolve = [&](const char* key, double value) {
    if (get_float(key) != -1.0) return;
    if (value < 0)
      fail(DN_EINVAL, std::string("config key '") + key + "' is -1 (the paper's choice for the env), but the paper gives none for env '" +
                          env + "': set a value");
    values_[key] = value;
  };
  resolve("model.kl.alpha", kl.alpha);
  resolve("model.kl.beta_y", kl.beta);
  resolve("model.kl.beta_z", kl.beta);
  // Latent SAC on walker: lr 1e-4 and clipping at 100 ("training often collapses after obtaining good
  // return", App. A.3); elsewhere lr 3e-4 and no clipping.
  const bool walker = env.rfind("walker_walk", 0) == 0;
  resolve("policy.sac.lr", walker ? 1e-4 : 3e-4);
  resolve("policy.sac.grad_clip", walker ? 100.0 : 0.0);
  // Action repeat 0: the method's for the env (baselines.md §0: CURL 4, 2 on walker; the paper's 2 else).
  if (get_int("env.action_repeat") == 0)
    values_["env.action_repeat"] =
        int64_t{(get_string("model.kind") == "curl" || get_string("model.kind") == "pisac") && !walker ? 4 : 2};
  if (get_int("policy.pisac.initial_feature_steps") == -1)
    values_["policy.pisac.initial_feature_steps"] = int64_t{env.rfind("reacher", 0) == 0 ? 5000 : 10000};
  // Iterations 0: one update per agent step of a round.
  if (get_int("train.iterations") == 0)
    values_["train.iterations"] = std::max<int64_t>(1, get_int("train.interval") / get_int("env.action_repeat"));
  resolve_network_defaults();
}

void Config::resolve_network_defaults() {
  const bool video = has_video_background(get_string("env.id"));
  if (get_int("model.cnn_depth") == -1) values_["model.cnn_depth"] = int64_t{video ? 16 : 8};
  if (get_string("model.cnn_activation") == "auto") values_["model.cnn_activation"] = std::string(video ? "elu" : "relu");
  if (get_string("model.cnn_norm") == "auto") values_["model.cnn_norm"] = std::string(video ? "channel" : "none");
  if (get_float("model.kl.free_nats_x") == -1.0)
    values_["model.kl.free_nats_x"] = video && get_string("model.kind") == "denoised" ? 1.0 : 3.0;
  // TIA's loss weights (tia.md §10): the official DMC values; RoboDesk's as the Denoised MDP paper ran it.
  const bool desk = get_string("env.id").rfind("desk", 0) == 0;
  if (get_float("model.tia.adversarial_scale") == -1.0) values_["model.tia.adversarial_scale"] = desk ? 25000.0 : 20000.0;
  if (get_float("model.tia.distractor_recon_scale") == -1.0) values_["model.tia.distractor_recon_scale"] = desk ? 2.0 : 1.5;
}

bool Config::has_video_background(const std::string& env_id) {
  return env_id.find("_video_background") != std::string::npos;
}

void Config::require_resolved() const {
  if (get_int("model.cnn_depth") < 1 || get_string("model.cnn_activation") == "auto" ||
      get_string("model.cnn_norm") == "auto" || get_float("model.kl.free_nats_x") < 0 ||
      (get_string("model.kind") == "tia" &&
       (get_float("model.tia.adversarial_scale") < 0 || get_float("model.tia.distractor_recon_scale") < 0)))
    fail(DN_EINVAL, "config keys model.cnn_depth (-1), model.cnn_activation or model.cnn_norm (auto), "
                    "model.kl.free_nats_x, model.tia.adversarial_scale or model.tia.distractor_recon_scale (-1) are per-env "
                    "values that were not resolved for env '" + get_string("env.id") + "' (Config::resolve_env_defaults)");
}

void Config::validate() const {
  if (get_int("env.action_repeat") < 1 || get_int("train.iterations") < 1)
    fail(DN_EINVAL, "config keys 'env.action_repeat' and 'train.iterations' are 0 (per env) but were not resolved "
                    "(Config::resolve_env_defaults)");
  if (get_int("model.cnn_depth") == 0)
    fail(DN_EINVAL, "config key 'model.cnn_depth' must be -1 (per env) or >= 1");
  if (const double fn = get_float("model.kl.free_nats_x"); fn < 0 && fn != -1.0)
    fail(DN_EINVAL, "config key 'model.kl.free_nats_x' must be -1 (per env) or >= 0");
  for (const char* key : {"model.kl.alpha", "model.kl.beta_y", "model.kl.beta_z"}) {
    const double v = get_float(key);
    if (v < 0 && v != -1.0) fail(DN_EINVAL, std::string("config key '") + key + "' must be -1 (the paper's choice for the env) or >= 0");
  }
  const double beta_fn = get_float("model.kl.beta_free_nats_x");
  if (beta_fn >= 0 && beta_fn > get_float("model.kl.beta_x"))
    fail(DN_EINVAL, "config key 'model.kl.beta_free_nats_x' must be <= 'model.kl.beta_x'");
  for (const char* part : {"y", "z"}) {
    const std::string p = std::string("model.") + part;
    if ((get_int(p + ".belief_size") == 0) != (get_int(p + ".state_size") == 0))
      fail(DN_EINVAL, "config keys '" + p + ".belief_size' and '" + p + ".state_size' must both be 0 (disabled) or both > 0");
  }
  const int64_t episode_length = get_int("train.episode_length");
  const int64_t repeat = get_int("env.action_repeat");
  if (episode_length > 0 && (episode_length + repeat - 1) / repeat < get_int("train.chunk_length"))
    fail(DN_EINVAL, "config key 'train.episode_length' (" + std::to_string(episode_length) +
                        " env steps) gives training episodes shorter than 'train.chunk_length' (" +
                        std::to_string(get_int("train.chunk_length")) + " agent steps at 'env.action_repeat' " +
                        std::to_string(repeat) + "): no chunk could be sampled");
  for (const char* pixel : {"curl", "dbc", "pisac"}) {
    if ((get_string("model.kind") == pixel) != (get_string("policy.kind") == pixel))
      fail(DN_EINVAL, std::string("model.kind = ") + pixel + " and policy.kind = " + pixel + " go together (the encoder is the learner's: "
                      "give no --learner with --model " + pixel + ")");
    const int64_t window = std::string(pixel) == "pisac" ? 5 : 2;
    if (get_string("model.kind") == pixel && get_int("train.chunk_length") != window)
      fail(DN_EINVAL, std::string("model.kind = ") + pixel + " samples windows of " + std::to_string(window) +
                          " steps: train.chunk_length must be " + std::to_string(window));
  }
  if (get_int("policy.pisac.initial_feature_steps") < -1)
    fail(DN_EINVAL, "config key 'policy.pisac.initial_feature_steps' must be -1 (per env) or >= 0");
  if (get_string("model.kind") == "state" && get_string("policy.kind") != "sac")
    fail(DN_EINVAL, "model.kind = state has no world model to backpropagate through: it needs policy.kind = sac");
  if (get_string("model.kind") == "state" && get_int("train.chunk_length") < 2)
    fail(DN_EINVAL, "model.kind = state samples transitions as chunks of train.chunk_length >= 2");
  if (get_string("model.kind") == "tia" && (get_int("model.y.state_size") == 0 || get_int("model.z.state_size") != 0))
    fail(DN_EINVAL, "model.kind = tia has a task latent (model.x) and a distractor latent (model.y): set model.y's sizes "
                    "> 0 and model.z's to 0");
  for (const char* key : {"model.tia.adversarial_scale", "model.tia.distractor_recon_scale"}) {
    const double v = get_float(key);
    if (v < 0 && v != -1.0) fail(DN_EINVAL, std::string("config key '") + key + "' must be -1 (per env) or >= 0");
  }
  if (get_string("model.kind") == "dreamer" && (get_int("model.y.state_size") != 0 || get_int("model.z.state_size") != 0))
    fail(DN_EINVAL, "model.kind = dreamer has no y or z latent: set their sizes to 0");
}

std::string Config::to_toml() const {
  std::string out = "# Resolved denoise training configuration: every key, one per line.\n";
  for (const auto& [key, value] : values_) out += key + " = " + format(value) + "\n";
  return out;
}

std::vector<std::string> Config::differences(const Config& other) const {
  std::vector<std::string> diffs;
  for (const auto& [key, value] : values_) {
    const auto it = other.values_.find(key);
    const std::string theirs = it == other.values_.end() ? "(missing)" : format(it->second);
    if (theirs != format(value)) diffs.push_back(key + ": " + format(value) + " vs " + theirs);
  }
  for (const auto& [key, value] : other.values_)
    if (!values_.count(key)) diffs.push_back(key + ": (missing) vs " + format(value));
  return diffs;
}

std::vector<std::vector<std::string>> config_reference() {
  std::vector<std::vector<std::string>> rows;
  for (const auto& s : schema()) rows.push_back({s.key, type_name(s.paper), format(s.paper), s.doc});
  return rows;
}

RunSettings run_settings(const Config& c) {
  RunSettings s;
  s.env.id = c.get_string("env.id");
  s.env.action_repeat = static_cast<int>(c.get_int("env.action_repeat"));
  s.env.image_size = static_cast<int>(c.get_int("env.image_size"));
  s.train.seed = static_cast<uint64_t>(c.get_int("train.seed"));
  s.train.prefill_steps = c.get_int("train.prefill_steps");
  s.train.interval = c.get_int("train.interval");
  s.train.iterations = c.get_int("train.iterations");
  s.train.episode_length = c.get_int("train.episode_length");
  s.train.batch_size = static_cast<int>(c.get_int("train.batch_size"));
  s.train.chunk_length = static_cast<int>(c.get_int("train.chunk_length"));
  s.train.augment_shift = static_cast<int>(c.get_int("model.augment_shift"));
  s.train.exploration_noise = c.get_float("train.exploration_noise");
  s.test.interval = c.get_int("test.interval");
  s.test.episodes = static_cast<int>(c.get_int("test.episodes"));
  s.test.seed = static_cast<uint64_t>(c.get_int("test.seed"));
  s.test.policy = c.get_string("test.policy");
  s.checkpoint_interval = c.get_int("checkpoint.interval");
  s.model_kind = c.get_string("model.kind");
  return s;
}

model::FamilyConfig family_config(const Config& c, int64_t action_dim, int image_size) {
  c.require_resolved();
  model::FamilyConfig f;
  f.kind = c.get_string("model.kind");
  f.lr = c.get_float("model.lr");
  f.adam_eps = c.get_float("model.adam_eps");
  f.grad_clip = c.get_float("model.grad_clip");
  model::WorldModelConfig& m = f.network;
  m.sizes = {c.get_int("model.x.belief_size"), c.get_int("model.x.state_size"), c.get_int("model.y.belief_size"),
             c.get_int("model.y.state_size"),  c.get_int("model.z.belief_size"), c.get_int("model.z.state_size"),
             c.get_bool("model.z.prior_uses_y")};
  m.action_dim = action_dim;
  m.image_size = image_size;
  m.embedding_size = c.get_int("model.embedding_size");
  m.cnn_depth = c.get_int("model.cnn_depth");
  m.decoder_hidden = c.get_int("model.decoder_hidden");
  m.reward_hidden = c.get_int("model.reward_hidden");
  m.reward_scale = static_cast<float>(c.get_float("model.reward_scale"));
  m.min_std = static_cast<float>(c.get_float("model.min_std"));
  m.kl = {c.get_float("model.kl.alpha"),       c.get_float("model.kl.beta_x"),      c.get_float("model.kl.beta_y"),
          c.get_float("model.kl.beta_z"),      c.get_float("model.kl.free_nats_x"), c.get_float("model.kl.free_nats_y"),
          c.get_float("model.kl.free_nats_z"), c.get_float("model.kl.beta_free_nats_x")};
  m.kl.balance = c.get_float("model.kl.balance");
  f.tia.free_nats = c.get_float("model.tia.free_nats");
  f.tia.kl_scale = c.get_float("model.tia.kl_scale");
  f.tia.distractor_kl_scale = c.get_float("model.tia.distractor_kl_scale");
  f.tia.adversarial_scale = c.get_float("model.tia.adversarial_scale");
  f.tia.distractor_recon_scale = c.get_float("model.tia.distractor_recon_scale");
  f.tia.reward_opt_iters = static_cast<int>(c.get_int("model.tia.reward_opt_iters"));
  f.tia.reward_lr = c.get_float("model.tia.reward_lr");
  m.conv_style.activation = c.get_string("model.cnn_activation") == "elu" ? model::ConvActivation::elu : model::ConvActivation::relu;
  m.conv_style.channel_norm = c.get_string("model.cnn_norm") == "channel";
  return f;
}

agent::PolicyConfig policy_config(const Config& c) {
  agent::PolicyConfig p;
  p.kind = c.get_string("policy.kind");
  p.horizon = c.get_int("policy.horizon");
  p.discount = c.get_float("policy.discount");
  p.lambda = c.get_float("policy.lambda");
  p.actor_lr = c.get_float("policy.actor_lr");
  p.value_lr = c.get_float("policy.value_lr");
  p.grad_clip = c.get_float("policy.grad_clip");
  p.adam_eps = c.get_float("model.adam_eps");
  p.hidden = c.get_int("policy.hidden");
  p.actor_layers = c.get_int("policy.actor_layers");
  p.value_layers = c.get_int("policy.value_layers");
  p.mean_scale = c.get_float("policy.mean_scale");
  p.actor_entropy = c.get_float("policy.actor_entropy");
  p.init_std = c.get_float("policy.init_std");
  p.min_std = c.get_float("policy.min_std");
  // Latent SAC (algorithm.md §4b, baselines.md §1): the same tanh-Normal actor, twin ELU Q nets.
  agent::SacConfig& s = p.sac;
  s.actor_hidden = p.hidden;
  s.actor_layers = p.actor_layers;
  s.mean_scale = p.mean_scale;
  s.init_std = p.init_std;
  s.min_std = p.min_std;
  s.hidden = c.get_int("policy.sac.q_hidden");
  s.q_layers = c.get_int("policy.sac.q_layers");
  s.actor_lr = s.q_lr = s.alpha_lr = c.get_float("policy.sac.lr");
  s.actor_grad_clip = s.q_grad_clip = s.alpha_grad_clip = c.get_float("policy.sac.grad_clip");
  s.adam_eps = p.adam_eps;
  s.discount = p.discount;
  s.tau = c.get_float("policy.sac.tau");
  s.init_alpha = c.get_float("policy.sac.init_alpha");
  s.official_target_logprob = c.get_bool("policy.sac.official_target_logprob");
  s.activation = c.get_string("policy.sac.activation") == "relu" ? nn::MlpActivation::relu : nn::MlpActivation::elu;
  s.actor_kind = c.get_string("policy.sac.actor") == "clipped_log_std" ? agent::SacConfig::ActorKind::tanh_normal_clipped_log_std
                                                                         : agent::SacConfig::ActorKind::tanh_normal_scaled;
  s.init = c.get_string("policy.sac.init") == "orthogonal" ? agent::SacConfig::Init::orthogonal : agent::SacConfig::Init::torch_default;
  s.target_update_interval = c.get_int("policy.sac.target_update_interval");
  s.q_loss_half = c.get_string("policy.sac.q_loss") == "half";
  s.alpha_loss_uses_log_alpha = c.get_string("policy.sac.alpha_loss") == "log_alpha";
  // The pixel SAC core of CURL and DBC (baselines.md §3-4); image_size comes from the env (Networks).
  agent::PixelSacConfig& u = p.pixel;
  u.image_size = c.get_int("env.image_size");
  u.crop_size = c.get_int("policy.pixel.crop_size");
  u.frames = c.get_int("policy.pixel.frames");
  u.feature_dim = c.get_int("policy.pixel.feature_dim");
  u.conv_filters = c.get_int("policy.pixel.conv_filters");
  u.conv_layers = c.get_int("policy.pixel.conv_layers");
  u.hidden = c.get_int("policy.pixel.hidden");
  u.actor_lr = c.get_float("policy.pixel.actor_lr");
  u.critic_lr = c.get_float("policy.pixel.critic_lr");
  u.alpha_lr = c.get_float("policy.pixel.alpha_lr");
  u.init_alpha = c.get_float("policy.pixel.init_alpha");
  u.discount = p.discount;
  u.tau_q = c.get_float("policy.pixel.tau_q");
  u.tau_encoder = c.get_float("policy.pixel.tau_encoder");
  u.actor_update_interval = u.target_update_interval = c.get_int("policy.pixel.update_interval");
  static_cast<agent::PixelSacConfig&>(p.curl) = u;
  p.curl.encoder_lr = c.get_float("policy.curl.encoder_lr");
  p.curl.double_contrastive_step = c.get_bool("policy.curl.double_step");
  static_cast<agent::PixelSacConfig&>(p.dbc) = u;
  p.dbc.encoder_lr = c.get_float("policy.dbc.encoder_lr");
  p.dbc.decoder_lr = c.get_float("policy.dbc.decoder_lr");
  p.dbc.decoder_weight_decay = c.get_float("policy.dbc.decoder_weight_decay");
  p.dbc.bisim_coef = c.get_float("policy.dbc.bisim_coef");
  p.dbc.transition_hidden = c.get_int("policy.dbc.transition_hidden");
  agent::PisacConfig& q = p.pisac;
  q.image_size = u.image_size;
  q.frames = u.frames;
  q.feature_dim = u.feature_dim;
  q.conv_filters = u.conv_filters;
  q.conv_layers = u.conv_layers;
  q.hidden = u.hidden;
  q.lr = c.get_float("policy.pisac.lr");
  q.beta = c.get_float("policy.pisac.beta");
  q.discount = p.discount;
  q.initial_feature_steps = c.get_int("policy.pisac.initial_feature_steps");
  return p;
}

}  // namespace dn::train
