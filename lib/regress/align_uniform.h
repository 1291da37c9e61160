// Alignment + Uniformity contrastive pretraining (Wang & Isola 2020; baselines.md §6): the paper's general
// image-representation row of its joint-position regression (§5.1, Figure 5), trained on frames collected
// as the regression's training sets are, and written as an encoder run (regress/encoder_run.h) that
// run_regression fine-tunes like any trained run's encoder.
//
// What is the paper's, and what we chose where it gives nothing (README "Contrastive encoder"):
// - Loss: L_align(alpha = 2) + (L_uniform(t = 2)(f(x)) + L_uniform(t = 2)(f(y))) / 2 on L2-normalised
//   features of two augmented views x, y of each frame (the recipe's example code).
// - Views: contrastive_augment.h, the STL-10 augmentations, crops resized back to the frame size.
// - Encoder (not given by the paper): the world-model conv encoder of `preset` for the env (the Denoised
//   MDP rows' backbone, so the rows differ only in how it was trained), then a projection head
//   Linear(E, 1024) BatchNorm ReLU Linear(1024, 128) whose output is normalised (the recipe's fc7-fc8 with
//   its BatchNorm: without a normalisation the fresh conv encoder maps all frames of an env to nearly one
//   point, and the uniformity gradient through the L2 normalisation is too small to move it; measured, see
//   the README); the regression fine-tunes the encoder's E-dim output, the projection is kept in the file
//   but not used (SimCLR's practice; the recipe probes below its last layer too).
// - Optimiser: SGD, momentum 0.9, weight decay 1e-4, lr 0.12 x batch / 256 (the recipe's 0.36 at 768), x 0.1
//   at 155/200, 170/200 and 185/200 of the steps (its epochs 155, 170, 185 of 200). Minibatches without
//   replacement from a reshuffle of the frames at every epoch.
// - Data: frames of env_id played by the regression's random policies (uniform and correlated; lib/regress/
//   regress.h), every frame_stride-th frame kept, on env seeds of their own (set 2: derive_seed(seed, 17)
//   for envs, 18 for actions), disjoint from the regression's training and test episodes. The paper used
//   10^6 frames (its 5 policies) and 200 epochs of batch 768; the defaults here are a CPU-sized first run.
// Deterministic for a seed and a thread count: view (b, v) of step s draws from derive_seed(step seed, 2b + v).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "model/conv_nets.h"
#include "nn/modules.h"
#include "regress/contrastive_augment.h"
#include "regress/encoder_run.h"

namespace dn::analysis {

// Rows of f [B, D] divided by their L2 norm (at least 1e-12, as torch.nn.functional.normalize).
nn::Var l2_normalize_rows(nn::Var f);
// L_align(alpha = 2) = mean_i ||x_i - y_i||^2 over the rows of x and y [B, D].
nn::Var align_loss(nn::Var x, nn::Var y);
// L_uniform(t) = log mean_{i < j} exp(-t ||f_i - f_j||^2) over the distinct row pairs of f [B, D], B >= 2.
// The squared distances come from |f_i|^2 + |f_j|^2 - 2 f_i.f_j (one matrix product, not B^2 differences).
nn::Var uniform_loss(nn::Var f, float t = 2.0f);

inline constexpr int64_t kProjectionHidden = 1024, kProjectionOutput = 128;

// The conv encoder and the projection head; features() is what the regression fine-tunes.
class ContrastiveNet : public nn::Module {
 public:
  ContrastiveNet(const EncoderArchitecture& a, Rng& init);
  nn::Var features(nn::Var images) const { return (*encoder_)(images); }  // [N, E]
  nn::Var embed(nn::Var images) const;                                        // [N, 128], unit rows
  const model::Encoder& encoder() const { return *encoder_; }

 private:
  std::unique_ptr<model::Encoder> encoder_;
  std::unique_ptr<nn::Linear> hidden_, out_;
  std::unique_ptr<nn::BatchNormTrain> norm_;
};

struct PretrainOptions {
  std::string method = "align_uniform";  // the only one
  std::string env_id = "desk_tv_green_hue_noisy";
  std::string out_dir;          // required; must not hold an encoder run already
  std::string preset = "paper";  // the encoder's sizes: this preset's conv encoder for env_id
  int64_t samples = 10000;       // frames collected
  int frame_stride = 5;
  int64_t steps = 1000;
  int batch = 128;
  double lr = -1;  // < 0: 0.12 x batch / 256
  double momentum = 0.9, weight_decay = 1e-4;
  int64_t log_every = 50;  // a curve point every this many steps (and at the last)
  ViewAugmentation augmentation;  // the recipe's (the C API and the CLI offer no other)
  uint64_t seed = 0;
  int threads = 1;
};

// Progress: phase 0 = collecting (frames of frames_total), phase 1 = a curve point.
struct PretrainProgress {
  int phase = 0;
  int64_t frames = 0, frames_total = 0;
  int64_t step = 0, steps_total = 0;
  double loss = 0, align = 0, uniform = 0, lr = 0;
};
using PretrainProgressFn = std::function<bool(const PretrainProgress&)>;

// Means of the minibatch terms over the steps since the previous point; lr the last step's.
struct PretrainPoint {
  int64_t step = 0;
  double loss = 0, align = 0, uniform = 0, lr = 0;
};

struct PretrainResult {
  std::vector<PretrainPoint> curve;
  int64_t frames = 0, steps = 0;
  int image_size = 0;
  EncoderArchitecture architecture;
  int64_t encoder_parameters = 0, projection_parameters = 0;
  double lr = 0;  // the initial learning rate
  double collect_seconds = 0, train_seconds = 0;
};

// Curve points of a run: every log_every steps and the last one.
std::vector<int64_t> pretrain_log_steps(int64_t steps, int64_t log_every);

// The whole pretraining; writes out_dir (pretrain.json, then encoder.safetensors). Throws dn::Error:
// DN_EINVAL (bad options, an unknown method, out_dir already an encoder run, non-square frames),
// DN_ENOTFOUND (env id), DN_EIO (out_dir not writable), DN_EABORTED (the callback stopped it: nothing written).
PretrainResult run_pretrain(const PretrainOptions& options, const PretrainProgressFn& progress = {});

}  // namespace dn::analysis
