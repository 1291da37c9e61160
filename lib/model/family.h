// The world-model family interface (architecture.md, "Learner components"): what the trainer, the
// policy learners, acting agents and the analyses may ask of a world model, whatever latents it has.
// A family declares its latent features as named groups; group 0 is the signal, the part a policy sees
// (Denoised MDP's x, Dreamer's only latent); the other groups are the noise parts a family separates
// out (Denoised MDP's y and z). Nothing outside lib/model knows more of a family than this header.
// Families: rssm (model.kind denoised and dreamer, model/rssm_family.h) and tia (model.kind tia,
// model/tia_family.h). New families are new files here and one entry in make_world_model.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/rng.h"
#include "model/tia.h"
#include "model/world_model.h"
#include "nn/adam.h"
#include "nn/modules.h"

namespace dn::model {

using Metrics = std::vector<std::pair<std::string, double>>;

struct FeatureGroup {
  std::string name;  // "x", "y", "z" for the rssm family; what analyses and reports print
  int64_t size = 0;
};

// A family's per-episode filter state (the last posterior), opaque outside the family.
class FilterState {
 public:
  virtual ~FilterState() = default;
};

// What a filter computes: every group, or only the signal (what acting needs: a family with independent
// branches, TIA, then skips its noise branch and leaves the noise features zero).
enum class FilterScope { all, signal };

// An image a family can decode from a filtered sequence beside its full reconstruction: "signal" and
// "noise" (what each part sees), and family-specific ones ("mask").
struct DecodeView {
  std::string name, label;  // label: for panels, e.g. "signal x_t, y_0"
};

// What one step on a training batch gives: named terms for the logs, and the posterior signal features
// of every (t, b), detached and time-major [T * B, signal size]: the policy learners' input.
struct ModelStep {
  Metrics terms;  // "loss/total", "loss/obs", "mse/reward_x", ... (the trainer logs them under train/)
  std::vector<float> signal;
  double grad_norm = 0;  // global L2 norm of the gradients before clipping (0 without an update)
};

class WorldModelFamily {
 public:
  virtual ~WorldModelFamily() = default;

  virtual const char* family() const = 0;  // "rssm": names the family's tensors in checkpoints
  virtual const char* kind() const = 0;    // the config's model.kind
  virtual const std::vector<FeatureGroup>& feature_groups() const = 0;
  int64_t signal_size() const { return feature_groups().front().size; }
  int64_t feature_size() const;  // all groups
  virtual int image_size() const = 0;
  virtual int64_t action_dim() const = 0;

  // Filter the batch through the model and build its loss; with `update`, one gradient step of its
  // optimisers (clipped at grad_clip). The tape is cleared first and refers to batch.images: keep the batch
  // alive and unchanged until the tape is cleared.
  virtual ModelStep step(nn::Tape& tape, const SequenceBatch& batch, Rng& rng, bool update) = 0;

  // Imagination in the signal latent, for learners that backpropagate through the dynamics: one
  // reparameterised prior step [N, signal] x [N, A] -> [N, signal], the signal's reward head [N, 1],
  // and the parameters of both (frozen by the learner while its actor learns through them).
  virtual nn::Var imagine_step(nn::Var signal, nn::Var action, Rng& rng) const = 0;
  virtual nn::Var reward(nn::Var signal) const = 0;
  virtual std::vector<nn::Parameter*> imagination_parameters() const = 0;

  // Filtering as an acting agent does: from the state of an episode start, feed `steps` frames (uint8
  // HWC of image_size()) with the actions that led to them ([steps, A], row t = a_{t-1}; zero at the
  // episode start) and write each step's features [steps, feature_size()], all groups in order: the
  // posterior samples, or the posterior means with posterior_mean (the recurrence always continues from
  // the samples). Only reads the model: threads may filter concurrently, each with its own state and tape.
  virtual std::unique_ptr<FilterState> start_episode(FilterScope scope = FilterScope::all) const = 0;
  virtual void filter(FilterState& state, const uint8_t* frames, const float* actions, int64_t steps,
                      bool posterior_mean, nn::Tape& tape, Rng& rng, float* features) const = 0;
  // Decoded observations of feature rows [count, feature_size()], uint8 HWC (the decoder's mean).
  virtual void decode(const float* features, int64_t count, uint8_t* images) const = 0;
  // The views of a filtered sequence's features [steps, feature_size()] (one episode, in order), uint8
  // HWC like decode. Default, for a family whose groups share one decoder: with noise groups, "signal" =
  // decode with the noise groups held at their step-0 values (Dec(x_t, y_0, z_0)) and "noise" = decode
  // with the signal held (Dec(x_0, y_t, z_t)); none with one group. Throws DN_EINVAL for a bad index.
  virtual std::vector<DecodeView> decode_views() const;
  virtual void decode_view(size_t view, const float* features, int64_t steps, uint8_t* images) const;
  // The pixel encoder (the regression experiment fits heads on it).
  virtual const Encoder& encoder() const = 0;

  // Checkpoints: every parameter (names unique within the family) and the optimisers by name.
  virtual std::vector<nn::Parameter*> parameters() const = 0;
  virtual std::vector<std::pair<std::string, nn::Adam*>> optimizers() = 0;
  std::vector<std::pair<std::string, const nn::Adam*>> optimizers() const;

  // Data-parallel training (lib/dist): every optimiser step first averages its gradients over the
  // processes through `sync` (not owned; null, the default: one process).
  void set_gradient_sync(nn::GradientSync* sync) { gradient_sync_ = sync; }

 protected:
  nn::GradientSync* gradient_sync_ = nullptr;
  // For decode and decode_view: feature rows [count, feature_size()] in chunks on a tape of its own;
  // image_of(rows) gives the chunk's images [n, C, S, S] (C = 3, or 1 for a gray image written to all
  // three channels) and the offset added before x 255 (model_output_to_frames).
  void decode_in_chunks(const float* features, int64_t count, uint8_t* images,
                        const std::function<std::pair<nn::Var, float>(nn::Var rows)>& image_of) const;
};

// The family that config.kind names ("denoised", "dreamer": the rssm family; "tia"). Throws DN_EINVAL
// otherwise. lr, adam_eps and grad_clip apply to every model-side Adam (TIA: each clips its own group).
struct FamilyConfig {
  std::string kind = "denoised";
  WorldModelConfig network;
  double lr = 6e-4, adam_eps = 1e-7, grad_clip = 100.0;
  TiaWeights tia{};  // model.kind = tia only
};
std::unique_ptr<WorldModelFamily> make_world_model(const FamilyConfig& config, Rng& init);

}  // namespace dn::model
