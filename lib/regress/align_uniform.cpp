#include "regress/align_uniform.h"

#include <omp.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/file_io.h"
#include "core/rng.h"
#include "envs/registry.h"
#include "nn/sgd.h"
#include "nn/threads.h"
#include "regress/contrastive_augment.h"
#include "regress/regress.h"

namespace dn::analysis {

using nn::Var;

namespace {

constexpr uint64_t kInitStream = 15, kBatchStream = 16;  // as the regression's (regress.h)
constexpr int kPretrainSet = 2;                           // collect_labelled_frames' set of pretraining frames
constexpr double kLrPer256 = 0.12;
constexpr double kLrDecayAt[3] = {155.0 / 200, 170.0 / 200, 185.0 / 200};

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void validate(const PretrainOptions& o) {
  if (o.method != "align_uniform")
    fail(DN_EINVAL, "pretrain: unknown method '" + o.method + "' (known: align_uniform)");
  if (o.env_id.empty()) fail(DN_EINVAL, "pretrain: env_id is empty");
  if (o.out_dir.empty()) fail(DN_EINVAL, "pretrain: out_dir is empty (the encoder run's directory)");
  if (is_encoder_run(o.out_dir))
    fail(DN_EINVAL, "pretrain: " + o.out_dir + " already holds an encoder run; choose another directory");
  if (o.samples < 2) fail(DN_EINVAL, "pretrain: samples must be >= 2");
  if (o.frame_stride < 1) fail(DN_EINVAL, "pretrain: frame_stride must be >= 1");
  if (o.steps < 1) fail(DN_EINVAL, "pretrain: steps must be >= 1");
  if (o.batch < 2) fail(DN_EINVAL, "pretrain: batch must be >= 2 (the uniformity loss needs pairs)");
  if (o.batch > o.samples)
    fail(DN_EINVAL, "pretrain: batch " + std::to_string(o.batch) + " is larger than the " + std::to_string(o.samples) +
                        " frames collected");
  if (!std::isfinite(o.lr)) fail(DN_EINVAL, "pretrain: lr must be finite (< 0: 0.12 x batch / 256)");
  if (o.lr == 0) fail(DN_EINVAL, "pretrain: lr must not be 0");
  if (!(o.momentum >= 0 && o.momentum < 1)) fail(DN_EINVAL, "pretrain: momentum must be in [0, 1)");
  if (!(o.weight_decay >= 0) || !std::isfinite(o.weight_decay)) fail(DN_EINVAL, "pretrain: weight_decay must be >= 0");
  if (o.log_every < 1) fail(DN_EINVAL, "pretrain: log_every must be >= 1");
  if (o.threads < 1) fail(DN_EINVAL, "pretrain: threads must be >= 1");
}

double lr_at(double base, int64_t step, int64_t steps) {  // step counts from 1
  double lr = base;
  for (const double at : kLrDecayAt)
    if (static_cast<double>(step - 1) >= at * static_cast<double>(steps)) lr *= 0.1;
  return lr;
}

std::string to_json(const PretrainOptions& o, const PretrainResult& r) {
  nlohmann::ordered_json j;
  j["method"] = o.method;
  j["env_id"] = o.env_id;
  j["preset"] = o.preset;
  j["architecture"] = {{"image_size", r.architecture.image_size},
                       {"cnn_depth", r.architecture.cnn_depth},
                       {"embedding_size", r.architecture.embedding_size},
                       {"projection", {kProjectionHidden, kProjectionOutput}}};
  j["samples"] = o.samples;
  j["frame_stride"] = o.frame_stride;
  j["steps"] = o.steps;
  j["batch"] = o.batch;
  j["lr"] = r.lr;
  j["momentum"] = o.momentum;
  j["weight_decay"] = o.weight_decay;
  j["seed"] = o.seed;
  j["threads"] = o.threads;
  j["encoder_parameters"] = r.encoder_parameters;
  j["projection_parameters"] = r.projection_parameters;
  j["collect_seconds"] = r.collect_seconds;
  j["train_seconds"] = r.train_seconds;
  nlohmann::ordered_json curve = nlohmann::ordered_json::array();
  for (const PretrainPoint& p : r.curve)
    curve.push_back({{"step", p.step}, {"loss", p.loss}, {"align", p.align}, {"uniform", p.uniform}, {"lr", p.lr}});
  j["curve"] = curve;
  return j.dump(2) + "\n";
}

}  // namespace

Var l2_normalize_rows(Var f) {
  const Var norm = nn::clamp_min(nn::sqrt(nn::sum(nn::square(f), 1, true)), 1e-12f);
  return f / norm;
}

Var align_loss(Var x, Var y) { return nn::mean(nn::sum(nn::square(x - y), 1)); }

Var uniform_loss(Var f, float t) {
  nn::Tape& tape = *f.tape;
  const int64_t B = f.shape()[0];
  if (B < 2) fail(DN_EINVAL, "uniform_loss: needs at least 2 rows");
  const Var sq = nn::sum(nn::square(f), 1, true);                                  // [B, 1]
  const Var d2 = sq + nn::reshape(sq, nn::Shape{1, B}) - 2.0f * nn::linear(f, f, Var{});  // [B, B]
  std::vector<float> upper(static_cast<size_t>(B * B), 0.0f);
  for (int64_t i = 0; i < B; ++i)
    for (int64_t j = i + 1; j < B; ++j) upper[static_cast<size_t>(i * B + j)] = 1.0f;
  // exp(-t d2) lies in [e^-4t, 1] for unit rows: no shift is needed against overflow.
  const Var pairs = nn::sum(nn::exp(-t * d2) * tape.constant(nn::Shape{B, B}, upper));
  return nn::log(pairs * (2.0f / static_cast<float>(B * (B - 1))));
}

ContrastiveNet::ContrastiveNet(const EncoderArchitecture& a, Rng& init) {
  encoder_ = std::make_unique<model::Encoder>(a.image_size, a.cnn_depth, a.embedding_size, init);
  hidden_ = std::make_unique<nn::Linear>(a.embedding_size, kProjectionHidden, init);
  norm_ = std::make_unique<nn::BatchNormTrain>(kProjectionHidden, 1e-5f);  // torch.nn.BatchNorm1d's eps
  out_ = std::make_unique<nn::Linear>(kProjectionHidden, kProjectionOutput, init);
  register_module("encoder", *encoder_);
  register_module("projection.hidden", *hidden_);
  register_module("projection.norm", *norm_);
  register_module("projection.out", *out_);
}

Var ContrastiveNet::embed(Var images) const {
  const Var h = nn::relu((*norm_)((*hidden_)(features(images))));
  return l2_normalize_rows((*out_)(h));
}

std::vector<int64_t> pretrain_log_steps(int64_t steps, int64_t log_every) {
  std::vector<int64_t> out;
  if (log_every < 1 || steps < 1) return out;
  for (int64_t s = log_every; s < steps; s += log_every) out.push_back(s);
  out.push_back(steps);
  return out;
}

PretrainResult run_pretrain(const PretrainOptions& o, const PretrainProgressFn& progress) {
  validate(o);
  nn::set_num_threads(1);  // collection acts one frame at a time (see run_regression)
  const envs::EnvInfo info = envs::make_env(o.env_id, 0)->info();
  if (info.obs_height != info.obs_width || info.obs_channels != 3)
    fail(DN_EINVAL, "pretrain: " + o.env_id + " gives non-square or non-RGB images");
  PretrainResult r;
  r.architecture = preset_encoder_architecture(o.preset, o.env_id, info.obs_height);
  {
    std::error_code ec;
    std::filesystem::create_directories(o.out_dir, ec);
    if (ec) fail(DN_EIO, "pretrain: cannot create " + o.out_dir + ": " + ec.message());
  }

  const auto t_collect = std::chrono::steady_clock::now();
  RegressProgressFn collect_progress;
  if (progress)
    collect_progress = [&](const RegressProgress& q) {
      PretrainProgress p;
      p.phase = 0;
      p.frames = q.frames;
      p.frames_total = q.frames_total;
      return progress(p);
    };
  const LabelledFrames frames =
      collect_labelled_frames(o.env_id, o.samples, 0, 1, o.frame_stride, kPretrainSet, o.seed, nullptr, collect_progress);
  r.collect_seconds = seconds_since(t_collect);
  r.frames = frames.count;
  r.image_size = frames.height;

  const auto t_train = std::chrono::steady_clock::now();
  nn::set_num_threads(o.threads);
  Rng init(derive_seed(o.seed, kInitStream));
  ContrastiveNet net(r.architecture, init);
  r.encoder_parameters = net.encoder().parameter_count();
  r.projection_parameters = net.parameter_count() - r.encoder_parameters;
  r.lr = o.lr > 0 ? o.lr : kLrPer256 * o.batch / 256.0;
  nn::Sgd sgd(net.parameters(), nn::SgdOptions{.lr = r.lr, .momentum = o.momentum, .weight_decay = o.weight_decay});
  nn::Tape tape;
  tape.set_release_grads(true);
  Rng batch_rng(derive_seed(o.seed, kBatchStream));
  EpochBatches batches(frames.count);
  const int S = frames.height, B = o.batch;
  const int64_t view_floats = int64_t{3} * S * S, frame_bytes = view_floats;
  std::vector<float> views[2] = {std::vector<float>(static_cast<size_t>(B * view_floats)),
                                 std::vector<float>(static_cast<size_t>(B * view_floats))};
  const std::vector<int64_t> log_steps = pretrain_log_steps(o.steps, o.log_every);
  size_t next_log = 0;
  double sums[3] = {0, 0, 0};
  int64_t summed = 0;
  for (int64_t step = 1; step <= o.steps; ++step) {
    const int64_t* rows = batches.next(B, batch_rng);
    const uint64_t step_seed = batch_rng.next_u64();
    // Every view draws from its own stream, so the split over threads changes no value.
#pragma omp parallel for schedule(static) num_threads(o.threads) if (o.threads > 1)
    for (int k = 0; k < 2 * B; ++k) {
      Rng view_rng(derive_seed(step_seed, static_cast<uint64_t>(k)));
      const int b = k / 2, v = k % 2;
      augment_view(frames.frames.data() + rows[b] * frame_bytes, S, o.augmentation, view_rng,
                   views[v].data() + b * view_floats);
    }
    const double lr = lr_at(r.lr, step, o.steps);
    sgd.set_lr(lr);
    tape.clear();
    const Var fx = net.embed(tape.constant(nn::Shape{B, 3, S, S}, views[0]));
    const Var fy = net.embed(tape.constant(nn::Shape{B, 3, S, S}, views[1]));
    const Var align = align_loss(fx, fy);
    const Var uniform = (uniform_loss(fx) + uniform_loss(fy)) * 0.5f;
    const Var loss = align + uniform;
    if (!std::isfinite(loss.item()))
      fail(DN_EINTERNAL, "pretrain: the loss is not finite at step " + std::to_string(step) + " (lr " +
                             std::to_string(lr) + "; a smaller lr may help)");
    sums[0] += loss.item();
    sums[1] += align.item();
    sums[2] += uniform.item();
    ++summed;
    sgd.zero_grad();
    tape.backward(loss);
    sgd.step();
    if (next_log < log_steps.size() && step == log_steps[next_log]) {
      ++next_log;
      const double n = static_cast<double>(summed);
      const PretrainPoint p{step, sums[0] / n, sums[1] / n, sums[2] / n, lr};
      r.curve.push_back(p);
      sums[0] = sums[1] = sums[2] = 0;
      summed = 0;
      if (progress) {
        PretrainProgress q;
        q.phase = 1;
        q.step = step;
        q.steps_total = o.steps;
        q.loss = p.loss;
        q.align = p.align;
        q.uniform = p.uniform;
        q.lr = lr;
        if (!progress(q)) fail(DN_EABORTED, "pretrain: stopped by the progress callback (nothing written)");
      }
    }
  }
  r.steps = o.steps;
  r.train_seconds = seconds_since(t_train);

  const std::filesystem::path dir(o.out_dir);
  write_file((dir / "pretrain.json").string(), to_json(o, r));
  const std::vector<nn::Parameter*> params = net.parameters();
  nn::Metadata meta{{"denoise.encoder_run", "1"},
                    {"method", o.method},
                    {"env_id", o.env_id},
                    {"image_size", std::to_string(r.architecture.image_size)},
                    {"cnn_depth", std::to_string(r.architecture.cnn_depth)},
                    {"embedding_size", std::to_string(r.architecture.embedding_size)}};
  // Written under another name and renamed: a killed run never leaves a file that passes for a finished one.
  const std::string path = (dir / kEncoderRunFile).string(), partial = path + ".partial";
  write_file(partial, nn::encode_safetensors(nn::parameter_tensors(params), meta));
  std::error_code ec;
  std::filesystem::rename(partial, path, ec);
  if (ec) fail(DN_EIO, "pretrain: cannot rename " + partial + " to " + path + ": " + ec.message());
  return r;
}

}  // namespace dn::analysis
