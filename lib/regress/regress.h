// Joint-position regression (the paper's §5.1 non-control task, Figure 5 and appendix "Robot Arm Joint
// Position Regression"): label env frames with the first K values of the true state (the joint
// positions), then train a conv encoder plus an MLP head to predict them from single frames, either
// fine-tuning a trained run's encoder or from random weights, and follow the held-out test MSE.
//
// Protocol (what the paper gives, and our choices where it gives nothing):
// - Data. Episodes of the env, each played by one policy of a mix, in turn (episode e uses policy
//   e mod P, so every policy contributes an equal share, as the paper enforces): (0) uniform random
//   actions in [-1, 1]; (1) temporally correlated random actions, a_t = clip(0.9 a_{t-1} + 0.3 n_t, -1, 1)
//   with n_t standard normal and a_0 uniform; (2) when an encoder run is given, it was trained on this
//   env id and use_agent_policy is set, the run's policy with its training exploration noise (the paper
//   uses SAC policies at four stages of training plus a random one; ours are what a run provides).
//   Every frame_stride-th frame of an episode is kept (from the reset frame on), with its label
//   state[offset, offset + K) (offset 0 by default: the first K values); episodes run to the time limit unless enough frames are kept. The random policies do
//   not render the frames they skip (the env's dynamics and noise processes advance the same either way).
//   Training and test sets come from disjoint env seeds: episode e of the training set runs on env seed
//   derive_seed(derive_seed(seed, 11), e), of the test set derive_seed(derive_seed(seed, 12), e); the
//   policies' action streams use the streams 13 (train) and 14 (test) the same way. With frames = F > 1
//   a sample is the kept frame and the F - 1 frames before it (the reset frame repeated before the start;
//   every frame rendered), labelled with the last frame's state; frames come at the env's action repeat.
// - Model. The world model's conv encoder (lib/model/conv_nets.h) on frames scaled to [-0.5, 0.5] (each of
//   F frames, features concatenated: F x E), then an MLP head Linear(F E, 256) ELU Linear(256, 256) ELU
//   Linear(256, K). Fine-tuning copies the run's encoder weights; from scratch the same architecture is
//   initialised from derive_seed(seed, 15) (the head always is). A pixel baseline's run (CURL, DBC, PI-SAC;
//   F must be its stack depth, the env rendered at its size) brings its stack encoder instead: its
//   observation_features (CURL and DBC: after the LayerNorm; PI-SAC: its encoder's output) of the centre
//   crop, 0..255 inputs. Both encoder and head are trained.
// - Loss: MSE over the batch and the K dims of the standardized labels ((label - mean) / std with the
//   training set's per-dim mean and std; std below 1e-6 is taken as 1). Reported MSEs are in label units,
//   averaged over the K dims.
// - Optimiser: Adam, lr 8e-5, betas (0.9, 0.999), eps 1e-8 (PyTorch's defaults), weight decay (L2, as
//   torch.optim.Adam) 3e-5 when fine-tuning and 0 from scratch (the paper's choice), on every parameter;
//   no gradient clipping. Minibatches of `batch` frames drawn without replacement from a reshuffle of
//   the training set at every epoch (stream derive_seed(seed, 16)).
// - Evaluation: test MSE at step 0, every eval_every steps and at the last step.
// Collection runs on one worker thread, training on `threads`. Deterministic for a seed and a thread
// count (the nn engine's guarantee).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "model/conv_nets.h"
#include "nn/modules.h"
#include "regress/encoder_run.h"

namespace dn::train {
struct LoadedAgent;
class Networks;
}

namespace dn::analysis {

inline constexpr const char* kRegressDefaultEnv = "desk_tv_green_hue_noisy";

struct RegressOptions {
  std::string env_id = kRegressDefaultEnv;
  std::string encoder_run;     // run, checkpoint or encoder-run directory (regress/encoder_run.h); empty: none
  bool scratch = false;        // random encoder weights (the architecture of encoder_run if given, else preset)
  std::string preset = "paper";  // architecture preset for scratch without encoder_run
  int64_t train_size = 5000, test_size = 1000;
  int label_dims = 9;
  int label_offset = 0;  // labels are state[label_offset, label_offset + label_dims)
  int64_t steps = 5000, eval_every = 250;
  int batch = 32;
  int hidden = 256;
  double lr = 8e-5;
  double weight_decay = -1;  // < 0: 3e-5 when fine-tuning, 0 from scratch
  int frame_stride = 5;
  int frames = 1;  // frames per sample: 1, or a stack (3: the pixel baselines' depth)
  bool use_agent_policy = true;
  uint64_t seed = 0;
  int threads = 1;
};

// Policies of the data mix.
enum class RegressPolicy : int32_t { Uniform = 0, Correlated = 1, Agent = 2 };

// Samples of `stack` frames each (uint8 HWC, oldest first; [count, stack, H, W, 3]) with labels [count,
// label_dims] (of each sample's last frame) and the policy that produced each.
struct LabelledFrames {
  int64_t count = 0;
  int height = 0, width = 0, channels = 3, label_dims = 0;
  int stack = 1;  // frames per sample
  std::vector<uint8_t> frames;
  std::vector<float> labels;
  std::vector<int32_t> policy;
  std::vector<uint64_t> env_seeds;  // one per episode played
};

// Progress: phase 0 = collecting (frames so far of the set being collected: 0 train, 1 test), phase 1 =
// training (an evaluation point). Return false to stop (the run then throws DN_EABORTED).
struct RegressProgress {
  int phase = 0;
  int set = 0;
  int64_t frames = 0, frames_total = 0;
  int64_t step = 0, steps_total = 0;
  double train_mse = 0, test_mse = 0;
};
using RegressProgressFn = std::function<bool(const RegressProgress&)>;

// One evaluation point. train_mse: the mean of the minibatch MSEs (label units) since the previous point
// (NaN at step 0).
struct RegressPoint {
  int64_t step = 0;
  double train_mse = 0, test_mse = 0;
};

struct RegressResult {
  std::vector<RegressPoint> curve;
  double final_train_mse = 0;  // the whole training set, after the last step
  double final_test_mse = 0;
  std::vector<double> final_test_mse_per_dim;
  double baseline_test_mse = 0;  // predicting the training mean: the MSE of a model that learned nothing
  int64_t train_rows = 0, test_rows = 0;
  int label_dims = 0, policies = 0, image_size = 0;
  bool fine_tuned = false;
  double weight_decay = 0;
  int64_t encoder_parameters = 0, head_parameters = 0, embedding_size = 0;
  double collect_seconds = 0, train_seconds = 0;  // wall clock
};

// The encoder + MLP head. A sample is `frames` consecutive frames (uint8 HWC, oldest first); the encoder is
// either a world-model conv encoder applied to each frame, the features concatenated (frames x E: the
// paper's way to compare single-frame encoders with stack encoders), or a pixel learner's encoder of the
// whole stack (CURL, DBC, PI-SAC: its observation_features, the representation `denoise probe` reads).
class RegressionNet : public nn::Module {
 public:
  RegressionNet(const EncoderArchitecture& a, int frames, int64_t hidden, int64_t outputs, Rng& init);
  RegressionNet(std::unique_ptr<train::Networks> pixel_learner, int frames, int image_size, int64_t hidden,
                int64_t outputs, Rng& init);
  ~RegressionNet() override;

  // n samples [n, frames, S, S, 3] uint8 -> the input floats of input_shape(n).
  void to_input(const uint8_t* samples, int64_t n, float* out) const;
  nn::Shape input_shape(int64_t n) const;
  int64_t input_size() const;  // floats per sample
  nn::Var features(nn::Var input) const;  // [n, embedding_size()]
  nn::Var operator()(nn::Var input) const { return (*head_)(features(input)); }
  // Parameter names: "encoder.*" (a world-model encoder) or the learner's own, and "head.*".
  std::vector<nn::Parameter*> encoder_parameters() const;
  std::vector<nn::Parameter*> trainable_parameters() const;  // the encoder's, then the head's
  int64_t embedding_size() const;
  int frames() const { return frames_; }
  model::Encoder* encoder() const { return encoder_.get(); }  // the world-model encoder, or null
  const nn::MLP& head() const { return *head_; }

 private:
  int frames_ = 1, image_size_ = 0;
  std::unique_ptr<model::Encoder> encoder_;
  std::unique_ptr<train::Networks> pixel_;
  std::unique_ptr<nn::MLP> head_;
};

// Copy the encoder weights of a loaded run (or of an encoder run) into net's encoder (every tensor
// checked). Throws DN_EINVAL if the architectures differ.
void copy_encoder_weights(const train::LoadedAgent& agent, RegressionNet& net);
void copy_encoder_weights(const EncoderRun& run, RegressionNet& net);

// The net run_regression trains for options.frames frames per sample: the encoder architecture of agent or
// encoder_run (both NULL: of options.preset) for image_size frames, with their encoder weights unless
// options.scratch; the rest initialised from derive_seed(options.seed, 15) (a pixel learner from scratch:
// its config with that seed). Throws DN_EINVAL if image_size differs from theirs, or a pixel learner's
// stack depth from options.frames.
std::unique_ptr<RegressionNet> make_regression_net(const RegressOptions& options, const train::LoadedAgent* agent,
                                                   int image_size, const EncoderRun* encoder_run = nullptr);

// Minibatches of row indices drawn without replacement from a reshuffle (Fisher-Yates from the end, rng.below)
// of [0, rows) at every epoch: the order of the regression and of the contrastive pretraining.
class EpochBatches {
 public:
  explicit EpochBatches(int64_t rows);
  // The next `batch` indices (batch <= rows), valid until the next call.
  const int64_t* next(int64_t batch, Rng& rng);

 private:
  std::vector<int64_t> order_;
  size_t position_;
};

// The conv encoder's sizes of a preset's world model for env_id's frames of image_size (64 or 96).
// Throws DN_EINVAL (an unknown preset, another image size).
EncoderArchitecture preset_encoder_architecture(const std::string& preset, const std::string& env_id, int image_size);

// Play episodes of env_id and keep `count` labelled frames (set 0: training seeds, 1: test seeds, 2: the
// contrastive pretraining's, align_uniform.h; env seeds from derive_seed(seed, 11 | 12 | 17), action
// streams from 13 | 14 | 18).
// Labels are state[label_offset, label_offset + label_dims). agent may be NULL (no agent policy).
// Throws DN_EINVAL (state_dim < label_offset + label_dims, bad sizes), DN_ENOTFOUND (env id), DN_EABORTED.
// sampling.frames > 1 keeps each sample with the frames before it (the reset frame repeated before an
// episode's start; every step is then rendered); sampling.image_size renders at that size (0: the env's).
struct FrameSampling {
  int frames = 1;
  int image_size = 0;
};
LabelledFrames collect_labelled_frames(const std::string& env_id, int64_t count, int label_offset, int label_dims,
                                       int frame_stride, int set, uint64_t seed, const train::LoadedAgent* agent,
                                       const RegressProgressFn& progress = {}, FrameSampling sampling = {});

// The whole experiment. Throws dn::Error: DN_EINVAL (bad options; the image size or action dim of the
// env differs from the encoder's; state_dim < label_offset + label_dims), DN_ENOTFOUND (env id, run), DN_EABORTED.
RegressResult run_regression(const RegressOptions& options, const RegressProgressFn& progress = {});

// Evaluation points of a run with these options: step 0, every eval_every steps and the last step.
std::vector<int64_t> regression_eval_steps(int64_t steps, int64_t eval_every);

}  // namespace dn::analysis
