#include "regress/regress.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include "agent/acting.h"
#include "agent/frame_stack.h"
#include "core/error.h"
#include "core/rng.h"
#include "envs/registry.h"
#include "model/family.h"
#include "model/world_model.h"
#include "nn/adam.h"
#include "nn/threads.h"
#include "train/config.h"
#include "train/loaded_agent.h"
#include "train/networks.h"

namespace dn::analysis {

using nn::Var;

namespace {

// Random streams of the experiment (derive_seed(seed, id)); see regress.h.
constexpr uint64_t kTrainEnvStream = 11, kTestEnvStream = 12, kTrainActionStream = 13, kTestActionStream = 14,
                   kInitStream = 15, kBatchStream = 16, kPretrainEnvStream = 17, kPretrainActionStream = 18;
constexpr int64_t kEvalChunk = 100;  // frames per forward pass when evaluating
constexpr double kFineTuneWeightDecay = 3e-5;

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Per-dim mean and std of labels [n, K] (std below 1e-6 taken as 1).
void label_stats(const LabelledFrames& d, std::vector<double>& mean, std::vector<double>& std_dev) {
  const int K = d.label_dims;
  mean.assign(K, 0.0);
  std_dev.assign(K, 0.0);
  for (int64_t i = 0; i < d.count; ++i)
    for (int k = 0; k < K; ++k) mean[k] += d.labels[i * K + k];
  for (int k = 0; k < K; ++k) mean[k] /= static_cast<double>(d.count);
  for (int64_t i = 0; i < d.count; ++i)
    for (int k = 0; k < K; ++k) {
      const double c = d.labels[i * K + k] - mean[k];
      std_dev[k] += c * c;
    }
  for (int k = 0; k < K; ++k) {
    std_dev[k] = std::sqrt(std_dev[k] / static_cast<double>(d.count));
    if (!(std_dev[k] >= 1e-6)) std_dev[k] = 1.0;
  }
}

// Per-dim MSE in label units of the net on a whole set.
std::vector<double> evaluate(const RegressionNet& net, const LabelledFrames& d, const std::vector<double>& mean,
                             const std::vector<double>& std_dev, nn::Tape& tape) {
  const int K = d.label_dims;
  const int64_t sample_bytes = net.input_size();
  std::vector<double> sse(K, 0.0);
  std::vector<float> images;
  for (int64_t r0 = 0; r0 < d.count; r0 += kEvalChunk) {
    const int64_t n = std::min(kEvalChunk, d.count - r0);
    images.resize(static_cast<size_t>(n * sample_bytes));
    net.to_input(d.frames.data() + r0 * sample_bytes, n, images.data());
    tape.clear();
    const Var pred = net(tape.constant(net.input_shape(n), images));
    const float* p = pred.data();
    for (int64_t i = 0; i < n; ++i)
      for (int k = 0; k < K; ++k) {
        const double e = static_cast<double>(p[i * K + k]) * std_dev[k] + mean[k] - d.labels[(r0 + i) * K + k];
        sse[k] += e * e;
      }
  }
  for (double& v : sse) v /= static_cast<double>(d.count);
  return sse;
}

double mean_of(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? std::numeric_limits<double>::quiet_NaN() : s / static_cast<double>(v.size());
}

void check_state_size(const std::string& env_id, int state_dim, int offset, int dims) {
  if (offset < 0) fail(DN_EINVAL, "regress: label_offset must be >= 0");
  if (state_dim < offset + dims)
    fail(DN_EINVAL, "regress: " + env_id + " has a state of " + std::to_string(state_dim) + " values, fewer than the " +
                        std::to_string(dims) + " label dims asked for" +
                        (offset ? " from offset " + std::to_string(offset) + " (" + std::to_string(offset + dims) + " needed)"
                                : std::string()));
}

}  // namespace

RegressionNet::RegressionNet(const EncoderArchitecture& a, int frames, int64_t hidden, int64_t outputs, Rng& init)
    : frames_(frames), image_size_(a.image_size) {
  if (frames < 1) fail(DN_EINVAL, "regress: frames must be >= 1");
  encoder_ = std::make_unique<model::Encoder>(a.image_size, a.cnn_depth, a.embedding_size, init);
  head_ = std::make_unique<nn::MLP>(frames * a.embedding_size, std::vector<int64_t>{hidden, hidden}, outputs, init,
                                    nn::MlpActivation::elu);
  register_module("encoder", *encoder_);
  register_module("head", *head_);
}

RegressionNet::RegressionNet(std::unique_ptr<train::Networks> pixel_learner, int frames, int image_size, int64_t hidden,
                             int64_t outputs, Rng& init)
    : frames_(frames), image_size_(image_size), pixel_(std::move(pixel_learner)) {
  if (!pixel_ || !pixel_->acts_on_frames()) fail(DN_EINTERNAL, "regress: not a pixel learner");
  head_ = std::make_unique<nn::MLP>(pixel_->policy->observation_feature_size(), std::vector<int64_t>{hidden, hidden},
                                    outputs, init, nn::MlpActivation::elu);
  register_module("head", *head_);
}

RegressionNet::~RegressionNet() = default;

int64_t RegressionNet::input_size() const { return int64_t{3} * frames_ * image_size_ * image_size_; }

nn::Shape RegressionNet::input_shape(int64_t n) const {
  const int64_t S = image_size_;
  return encoder_ ? nn::Shape{n * frames_, 3, S, S} : nn::Shape{n, input_size()};
}

void RegressionNet::to_input(const uint8_t* samples, int64_t n, float* out) const {
  const int S = image_size_;
  const int64_t frame_bytes = int64_t{3} * S * S, sample_bytes = frame_bytes * frames_;
  if (encoder_) {  // [n, F] frames, each CHW in [-0.5, 0.5]: the same layout as the bytes
    model::frames_to_model_input(samples, n * frames_, S, out);
    return;
  }
  std::vector<uint8_t> stack(static_cast<size_t>(sample_bytes));
  std::vector<const uint8_t*> frames(static_cast<size_t>(frames_));
  for (int64_t i = 0; i < n; ++i) {
    for (int f = 0; f < frames_; ++f) frames[static_cast<size_t>(f)] = samples + i * sample_bytes + f * frame_bytes;
    agent::stack_frames(frames.data(), frames_, S, S, stack.data());
    float* o = out + i * sample_bytes;
    for (int64_t k = 0; k < sample_bytes; ++k) o[k] = static_cast<float>(stack[static_cast<size_t>(k)]);
  }
}

Var RegressionNet::features(Var input) const {
  if (!encoder_) return pixel_->policy->observation_features(input);
  const Var e = (*encoder_)(input);  // [n F, E]
  return nn::reshape(e, nn::Shape{e.shape()[0] / frames_, frames_ * e.shape()[1]});
}

std::vector<nn::Parameter*> RegressionNet::encoder_parameters() const {
  return encoder_ ? encoder_->parameters() : pixel_->policy->observation_feature_parameters();
}

std::vector<nn::Parameter*> RegressionNet::trainable_parameters() const {
  std::vector<nn::Parameter*> p = encoder_parameters();
  for (nn::Parameter* q : head_->parameters()) p.push_back(q);
  return p;
}

int64_t RegressionNet::embedding_size() const {
  return encoder_ ? frames_ * encoder_->embedding_size() : pixel_->policy->observation_feature_size();
}

void copy_encoder_weights(const EncoderRun& run, RegressionNet& net) {
  nn::SafetensorsContent encoder;
  for (const auto& [name, tensor] : run.content.tensors)
    if (name.rfind("encoder.", 0) == 0) encoder.tensors.emplace(name, tensor);
  if (!net.encoder()) fail(DN_EINTERNAL, "regress: no world-model encoder to copy into");
  const std::vector<nn::Parameter*> to = net.encoder()->parameters();
  if (encoder.tensors.size() != to.size())
    fail(DN_EINVAL, "regress: the encoder run " + run.dir + " has " + std::to_string(encoder.tensors.size()) +
                        " encoder tensors, the regression encoder " + std::to_string(to.size()));
  try {
    nn::load_parameters(encoder, to);
  } catch (const Error& e) {
    fail(DN_EINVAL, "regress: the encoder run " + run.dir + " does not fit the regression encoder: " + e.what());
  }
}

void copy_encoder_weights(const train::LoadedAgent& agent, RegressionNet& net) {
  if (!agent.nets->model) fail(DN_EINVAL, "regress: the run has no world model (model.kind = state): no encoder to copy");
  if (!net.encoder()) fail(DN_EINTERNAL, "regress: no world-model encoder to copy into");
  const std::vector<nn::Parameter*> from = agent.nets->model->encoder().parameters();
  const std::vector<nn::Parameter*> to = net.encoder()->parameters();
  if (from.size() != to.size())
    fail(DN_EINVAL, "regress: the run's encoder has " + std::to_string(from.size()) + " tensors, the regression encoder " +
                        std::to_string(to.size()));
  for (size_t i = 0; i < from.size(); ++i) {
    if (!(from[i]->value.shape() == to[i]->value.shape()))
      fail(DN_EINVAL, "regress: encoder tensor " + from[i]->name + " has shape " + from[i]->value.shape().str() +
                          " in the run, " + to[i]->value.shape().str() + " in the regression encoder");
    to[i]->value = from[i]->value;
  }
}

EpochBatches::EpochBatches(int64_t rows) : order_(static_cast<size_t>(rows)), position_(order_.size()) {
  for (int64_t i = 0; i < rows; ++i) order_[static_cast<size_t>(i)] = i;
}

const int64_t* EpochBatches::next(int64_t batch, Rng& rng) {
  if (position_ + static_cast<size_t>(batch) > order_.size()) {
    for (size_t i = order_.size() - 1; i > 0; --i) std::swap(order_[i], order_[rng.below(i + 1)]);
    position_ = 0;
  }
  const int64_t* rows = order_.data() + position_;
  position_ += static_cast<size_t>(batch);
  return rows;
}

std::vector<int64_t> regression_eval_steps(int64_t steps, int64_t eval_every) {
  std::vector<int64_t> out{0};
  if (eval_every < 1) return out;
  for (int64_t s = eval_every; s < steps; s += eval_every) out.push_back(s);
  if (steps > 0) out.push_back(steps);
  return out;
}

LabelledFrames collect_labelled_frames(const std::string& env_id, int64_t count, int label_offset, int label_dims,
                                       int frame_stride, int set, uint64_t seed, const train::LoadedAgent* agent,
                                       const RegressProgressFn& progress, FrameSampling sampling) {
  if (count < 1) fail(DN_EINVAL, "regress: the set size must be >= 1");
  if (sampling.frames < 1) fail(DN_EINVAL, "regress: frames per sample must be >= 1");
  if (label_dims < 1) fail(DN_EINVAL, "regress: label_dims must be >= 1");
  if (frame_stride < 1) fail(DN_EINVAL, "regress: frame_stride must be >= 1");
  if (set < 0 || set > 2) fail(DN_EINVAL, "regress: frame set must be 0 (train), 1 (test) or 2 (pretraining)");
  const uint64_t env_root = derive_seed(seed, set == 0 ? kTrainEnvStream : set == 1 ? kTestEnvStream : kPretrainEnvStream);
  const uint64_t action_root =
      derive_seed(seed, set == 0 ? kTrainActionStream : set == 1 ? kTestActionStream : kPretrainActionStream);
  LabelledFrames d;
  d.label_dims = label_dims;
  d.stack = sampling.frames;
  const int policies = agent ? 3 : 2;
  std::vector<double> state;
  std::vector<float> action, previous;
  nn::Tape tape;
  dn::agent::ActingState acting;
  for (int64_t e = 0; d.count < count; ++e) {
    const uint64_t env_seed = derive_seed(env_root, static_cast<uint64_t>(e));
    envs::EnvParams params;  // the agent's policy acts at the action repeat it was trained with
    if (agent) params.action_repeat = agent->env_info.action_repeat;
    params.image_size = sampling.image_size;
    auto env = envs::make_env(env_id, env_seed, params);
    const envs::EnvInfo info = env->info();
    if (e == 0) {
      check_state_size(env_id, info.state_dim, label_offset, label_dims);
      if (info.obs_height != info.obs_width || info.obs_channels != 3)
        fail(DN_EINVAL, "regress: " + env_id + " gives " + std::to_string(info.obs_height) + "x" +
                            std::to_string(info.obs_width) + "x" + std::to_string(info.obs_channels) +
                            " images; the encoder takes square RGB images");
      if (agent && (agent->env_info.obs_height != info.obs_height || agent->env_info.action_dim != info.action_dim))
        fail(DN_EINVAL, "regress: the agent policy was trained for other image or action sizes than " + env_id + "'s");
      d.height = info.obs_height;
      d.width = info.obs_width;
      d.frames.reserve(static_cast<size_t>(count * d.stack * info.obs_height * info.obs_width * 3));
      d.labels.reserve(static_cast<size_t>(count * label_dims));
      state.resize(static_cast<size_t>(info.state_dim));
      action.resize(static_cast<size_t>(info.action_dim));
      previous.resize(action.size());
    }
    d.env_seeds.push_back(env_seed);
    const auto policy = static_cast<RegressPolicy>(e % policies);
    Rng rng(derive_seed(action_root, static_cast<uint64_t>(e)));
    if (policy == RegressPolicy::Agent) acting.reset(*agent->nets->model);
    const size_t frame_bytes = env->observation_size();
    std::vector<uint8_t> obs(frame_bytes);
    std::vector<std::vector<uint8_t>> history;  // the last d.stack frames, oldest first
    const auto keep = [&] {
      if (d.stack == 1) d.frames.insert(d.frames.end(), obs.begin(), obs.end());
      for (const auto& f : history) d.frames.insert(d.frames.end(), f.begin(), f.end());
      env->state(state.data(), state.size());
      for (int k = 0; k < label_dims; ++k) d.labels.push_back(static_cast<float>(state[static_cast<size_t>(label_offset + k)]));
      d.policy.push_back(static_cast<int32_t>(policy));
      ++d.count;
    };
    env->reset(obs.data(), obs.size());
    if (d.stack > 1) history.assign(static_cast<size_t>(d.stack), obs);
    keep();
    for (auto& a : previous) a = static_cast<float>(rng.uniform(-1.0, 1.0));
    for (int64_t t = 1; d.count < count; ++t) {
      switch (policy) {
        case RegressPolicy::Uniform:
          for (auto& a : action) a = static_cast<float>(rng.uniform(-1.0, 1.0));
          break;
        case RegressPolicy::Correlated:
          for (size_t i = 0; i < action.size(); ++i)
            action[i] = static_cast<float>(std::clamp(0.9 * previous[i] + 0.3 * rng.normal(), -1.0, 1.0));
          previous = action;
          break;
        case RegressPolicy::Agent:
          dn::agent::act(*agent->nets->model, *agent->nets->policy, acting, obs.data(), dn::agent::ActionMode::Explore,
                     agent->settings.train.exploration_noise, tape, rng, action.data());
          break;
      }
      const bool kept = t % frame_stride == 0;
      const bool render = kept || policy == RegressPolicy::Agent || d.stack > 1;
      const envs::StepOutcome out =
          env->step(action.data(), action.size(), render ? obs.data() : nullptr, render ? obs.size() : 0);
      if (d.stack > 1) {
        std::rotate(history.begin(), history.begin() + 1, history.end());
        history.back() = obs;
      }
      if (kept) keep();
      if (out.terminated || out.truncated) break;
    }
    if (progress) {
      RegressProgress p;
      p.phase = 0;
      p.set = set;
      p.frames = d.count;
      p.frames_total = count;
      if (!progress(p)) fail(DN_EABORTED, "regress: stopped by the progress callback");
    }
  }
  return d;
}

namespace {

void validate(const RegressOptions& o) {
  if (o.env_id.empty()) fail(DN_EINVAL, "regress: env_id is empty");
  if (o.encoder_run.empty() && !o.scratch)
    fail(DN_EINVAL, "regress: give an encoder run to fine-tune, or train from scratch");
  if (o.train_size < 1) fail(DN_EINVAL, "regress: train_size must be >= 1");
  if (o.test_size < 1) fail(DN_EINVAL, "regress: test_size must be >= 1");
  if (o.label_dims < 1) fail(DN_EINVAL, "regress: label_dims must be >= 1 (got " + std::to_string(o.label_dims) + ")");
  if (o.label_offset < 0) fail(DN_EINVAL, "regress: label_offset must be >= 0");
  if (o.steps < 0) fail(DN_EINVAL, "regress: steps must be >= 0");
  if (o.eval_every < 1) fail(DN_EINVAL, "regress: eval_every must be >= 1");
  if (o.batch < 1) fail(DN_EINVAL, "regress: batch must be >= 1");
  if (o.batch > o.train_size)
    fail(DN_EINVAL, "regress: batch " + std::to_string(o.batch) + " is larger than the training set (" +
                        std::to_string(o.train_size) + " frames)");
  if (o.hidden < 1) fail(DN_EINVAL, "regress: hidden must be >= 1");
  if (!(o.lr > 0) || !std::isfinite(o.lr)) fail(DN_EINVAL, "regress: lr must be finite and > 0");
  if (!std::isfinite(o.weight_decay)) fail(DN_EINVAL, "regress: weight_decay must be finite");
  if (o.frame_stride < 1) fail(DN_EINVAL, "regress: frame_stride must be >= 1");
  if (o.frames < 1 || o.frames > 16) fail(DN_EINVAL, "regress: frames must be in [1, 16] (got " + std::to_string(o.frames) + ")");
  if (o.threads < 1) fail(DN_EINVAL, "regress: threads must be >= 1");
}

}  // namespace

EncoderArchitecture preset_encoder_architecture(const std::string& preset, const std::string& env_id, int image_size) {
  if (image_size != 64 && image_size != 96)
    fail(DN_EINVAL, "regress: " + env_id + " gives " + std::to_string(image_size) + "x" + std::to_string(image_size) +
                        " images; the encoder takes 64x64 or 96x96");
  train::Config c = train::Config::preset(preset);
  c.set("env.id", env_id);
  c.resolve_network_defaults();
  // The image size of family_config is the env's; the conv sizes are the preset's for this env.
  const model::WorldModelConfig w = train::family_config(c, 1, image_size).network;
  return {image_size, w.cnn_depth, w.embedding_size};
}

namespace {

// A pixel baseline's stack encoder: a fresh copy of the run's learner, with its weights unless scratch.
std::unique_ptr<RegressionNet> make_pixel_regression_net(const RegressOptions& o, const train::LoadedAgent& agent,
                                                         int image_size) {
  const int depth = agent.nets->frames();
  if (o.frames != depth)
    fail(DN_EINVAL, "regress: the encoder of " + o.encoder_run + " (model.kind = " + agent.settings.model_kind +
                        ") takes stacks of " + std::to_string(depth) + " frames; give frames = " + std::to_string(depth) +
                        " (got " + std::to_string(o.frames) + ")");
  if (image_size != agent.env_info.obs_height)
    fail(DN_EINVAL, "regress: the encoder of " + o.encoder_run + " takes " + std::to_string(agent.env_info.obs_height) +
                        "-pixel renders, the frames are " + std::to_string(image_size));
  train::Config config = agent.config;
  if (o.scratch)  // another initialisation: the learner's, from the regression's seed
    config.set("train.seed", std::to_string(derive_seed(o.seed, kInitStream) >> 2));
  auto nets = std::make_unique<train::Networks>(config, agent.env_info.action_dim, image_size);
  if (!o.scratch) {
    nn::SafetensorsContent weights;
    for (const auto& [name, tensor] : agent.nets->parameter_tensors()) weights.tensors.emplace(name, *tensor);
    nets->load_parameters(weights);
  }
  Rng init(derive_seed(o.seed, kInitStream));
  return std::make_unique<RegressionNet>(std::move(nets), depth, image_size, o.hidden, o.label_dims, init);
}

}  // namespace

std::unique_ptr<RegressionNet> make_regression_net(const RegressOptions& o, const train::LoadedAgent* agent,
                                                   int image_size, const EncoderRun* encoder_run) {
  EncoderArchitecture arch;
  if (agent && agent->nets->acts_on_frames()) return make_pixel_regression_net(o, *agent, image_size);
  if (agent && !agent->nets->model)
    fail(DN_EINVAL, "regress: " + o.encoder_run + " has no world model (model.kind = state): no pixel encoder to start from");
  if (agent || encoder_run) {
    if (agent) {
      const model::WorldModelConfig c =
          train::family_config(agent->config, agent->env_info.action_dim, agent->env_info.obs_height).network;
      arch = {c.image_size, c.cnn_depth, c.embedding_size};
    } else {
      arch = encoder_run->architecture;
    }
    if (arch.image_size != image_size)
      fail(DN_EINVAL, "regress: " + o.env_id + " gives " + std::to_string(image_size) + "x" +
                          std::to_string(image_size) + " images, the encoder of " + o.encoder_run + " takes " +
                          std::to_string(arch.image_size) + "x" + std::to_string(arch.image_size));
  } else {
    arch = preset_encoder_architecture(o.preset, o.env_id, image_size);
  }
  Rng init(derive_seed(o.seed, kInitStream));
  auto net = std::make_unique<RegressionNet>(arch, o.frames, o.hidden, o.label_dims, init);
  if (!o.scratch) {
    if (agent) copy_encoder_weights(*agent, *net);
    if (encoder_run) copy_encoder_weights(*encoder_run, *net);
  }
  return net;
}

RegressResult run_regression(const RegressOptions& o, const RegressProgressFn& progress) {
  validate(o);
  // Collection encodes one frame at a time (the agent's policy): worker threads only add fork costs
  // there (3x slower measured with 2 threads on a loaded machine), so it runs on one.
  nn::set_num_threads(1);
  std::unique_ptr<train::LoadedAgent> agent;
  std::unique_ptr<EncoderRun> encoder_run;  // a pretrained encoder (no policy, no world model)
  if (is_encoder_run(o.encoder_run))
    encoder_run = std::make_unique<EncoderRun>(load_encoder_run(o.encoder_run));
  else if (!o.encoder_run.empty())
    agent = train::LoadedAgent::load(o.encoder_run);
  // A pixel baseline's encoder reads stacks at its own render size.
  FrameSampling sampling;
  sampling.frames = o.frames;
  if (agent && agent->nets->acts_on_frames()) sampling.image_size = agent->env_info.obs_height;
  // Check the env and the encoder agree before collecting anything.
  {
    envs::EnvParams params;
    params.image_size = sampling.image_size;
    const envs::EnvInfo info = envs::make_env(o.env_id, 0, params)->info();
    check_state_size(o.env_id, info.state_dim, o.label_offset, o.label_dims);
    if (info.obs_height != info.obs_width)
      fail(DN_EINVAL, "regress: " + o.env_id + " gives non-square images");
    (void)make_regression_net(o, agent.get(), info.obs_height, encoder_run.get());
  }
  // The agent's policy joins the mix when it acts on world-model features (a pixel baseline's acts on stacks).
  const bool agent_policy = agent && agent->nets->model && o.use_agent_policy && agent->settings.env.id == o.env_id;
  const train::LoadedAgent* policy_agent = agent_policy ? agent.get() : nullptr;

  RegressResult r;
  const auto t_collect = std::chrono::steady_clock::now();
  const LabelledFrames train_set =
      collect_labelled_frames(o.env_id, o.train_size, o.label_offset, o.label_dims, o.frame_stride, 0, o.seed,
                              policy_agent, progress, sampling);
  const LabelledFrames test_set =
      collect_labelled_frames(o.env_id, o.test_size, o.label_offset, o.label_dims, o.frame_stride, 1, o.seed,
                              policy_agent, progress, sampling);
  for (uint64_t a : train_set.env_seeds)
    for (uint64_t b : test_set.env_seeds)
      if (a == b) fail(DN_EINTERNAL, "regress: a training and a test episode share an env seed");
  r.collect_seconds = seconds_since(t_collect);

  const auto t_train = std::chrono::steady_clock::now();
  nn::set_num_threads(o.threads);
  const int S = train_set.height, K = o.label_dims;
  std::unique_ptr<RegressionNet> net = make_regression_net(o, agent.get(), S, encoder_run.get());
  r.fine_tuned = (agent || encoder_run) && !o.scratch;
  r.weight_decay = o.weight_decay >= 0 ? o.weight_decay : r.fine_tuned ? kFineTuneWeightDecay : 0.0;
  r.train_rows = train_set.count;
  r.test_rows = test_set.count;
  r.label_dims = K;
  r.policies = policy_agent ? 3 : 2;
  r.image_size = S;
  for (const nn::Parameter* p : net->encoder_parameters()) r.encoder_parameters += p->value.numel();
  r.head_parameters = net->head().parameter_count();
  r.embedding_size = net->embedding_size();

  std::vector<double> mean, std_dev;
  label_stats(train_set, mean, std_dev);
  {
    std::vector<double> base(K, 0.0);
    for (int64_t i = 0; i < test_set.count; ++i)
      for (int k = 0; k < K; ++k) {
        const double e = test_set.labels[i * K + k] - mean[k];
        base[k] += e * e;
      }
    for (double& v : base) v /= static_cast<double>(test_set.count);
    r.baseline_test_mse = mean_of(base);
  }
  std::vector<float> targets(static_cast<size_t>(train_set.count * K));
  for (int64_t i = 0; i < train_set.count; ++i)
    for (int k = 0; k < K; ++k)
      targets[i * K + k] = static_cast<float>((train_set.labels[i * K + k] - mean[k]) / std_dev[k]);

  const std::vector<nn::Parameter*> params = net->trainable_parameters();
  nn::Adam adam(params, nn::AdamOptions{.lr = o.lr, .beta1 = 0.9, .beta2 = 0.999, .eps = 1e-8,
                                        .weight_decay = r.weight_decay});
  nn::Tape tape, eval_tape;
  tape.set_release_grads(true);
  Rng batch_rng(derive_seed(o.seed, kBatchStream));
  EpochBatches batches(train_set.count);
  const int64_t B = o.batch, sample_bytes = net->input_size();
  std::vector<float> images(static_cast<size_t>(B * sample_bytes)), batch_targets(static_cast<size_t>(B * K));
  const std::vector<int64_t> eval_steps = regression_eval_steps(o.steps, o.eval_every);
  size_t next_eval = 0;
  double train_sum = 0;
  int64_t train_batches = 0;
  std::vector<double> test_per_dim;
  const auto record = [&](int64_t step) {
    test_per_dim = evaluate(*net, test_set, mean, std_dev, eval_tape);
    RegressPoint p{step, train_batches ? train_sum / static_cast<double>(train_batches)
                                       : std::numeric_limits<double>::quiet_NaN(),
                   mean_of(test_per_dim)};
    r.curve.push_back(p);
    train_sum = 0;
    train_batches = 0;
    if (progress) {
      RegressProgress q;
      q.phase = 1;
      q.step = step;
      q.steps_total = o.steps;
      q.train_mse = p.train_mse;
      q.test_mse = p.test_mse;
      if (!progress(q)) fail(DN_EABORTED, "regress: stopped by the progress callback");
    }
  };
  record(0);
  ++next_eval;
  for (int64_t step = 1; step <= o.steps; ++step) {
    const int64_t* rows = batches.next(B, batch_rng);
    for (int64_t b = 0; b < B; ++b) {
      const int64_t idx = rows[b];
      net->to_input(train_set.frames.data() + idx * sample_bytes, 1, images.data() + b * sample_bytes);
      std::copy_n(targets.data() + idx * K, K, batch_targets.data() + b * K);
    }
    tape.clear();
    const Var pred = (*net)(tape.constant(net->input_shape(B), images));
    const Var loss = nn::mean(nn::square(pred - tape.constant(nn::Shape{B, K}, batch_targets)));
    if (!std::isfinite(loss.item())) fail(DN_EINTERNAL, "regress: the loss is not finite at step " + std::to_string(step));
    {
      const float* p = pred.data();
      double sse = 0;
      for (int64_t b = 0; b < B; ++b)
        for (int k = 0; k < K; ++k) {
          const double e = (static_cast<double>(p[b * K + k]) - batch_targets[b * K + k]) * std_dev[k];
          sse += e * e;
        }
      train_sum += sse / static_cast<double>(B * K);
      ++train_batches;
    }
    adam.zero_grad();
    tape.backward(loss);
    adam.step();
    if (next_eval < eval_steps.size() && step == eval_steps[next_eval]) {
      record(step);
      ++next_eval;
    }
  }
  r.final_test_mse_per_dim = test_per_dim;
  r.final_test_mse = r.curve.back().test_mse;
  r.final_train_mse = mean_of(evaluate(*net, train_set, mean, std_dev, eval_tape));
  r.train_seconds = seconds_since(t_train);
  return r;
}

}  // namespace dn::analysis
