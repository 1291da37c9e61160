// Adam as torch.optim.Adam (bias-corrected, optional L2 weight decay) and global-norm gradient clipping.
// Parameter groups: give each group (model, actor, value) its own Adam over its own parameters.
#pragma once

#include <map>
#include <span>
#include <string>
#include <vector>

#include "nn/tape.h"

namespace dn::nn {

struct AdamOptions {
  double lr = 1e-3;
  double beta1 = 0.9;
  double beta2 = 0.999;
  double eps = 1e-7;  // the Denoised MDP code's value (PyTorch's default is 1e-8)
  // torch.optim.Adam's weight_decay (L2, not AdamW): grad += weight_decay * param before the moments.
  // 0 (the default) leaves the update exactly as without it.
  double weight_decay = 0.0;
};

// Sets every gradient of `params` to 0 (what each optimiser's zero_grad does).
void zero_grads(std::span<Parameter* const> params);

class Adam {
 public:
  Adam(std::vector<Parameter*> params, AdamOptions options);

  void zero_grad();
  void step();  // one update from the parameters' current grads

  const std::vector<Parameter*>& parameters() const { return params_; }
  const AdamOptions& options() const { return options_; }
  void set_lr(double lr) { options_.lr = lr; }
  int64_t steps() const { return steps_; }

  // Moments as tensors named prefix + "exp_avg." + parameter name (and "exp_avg_sq."), and the step
  // count as metadata prefix + "step": ready for save_safetensors.
  void export_state(const std::string& prefix, std::vector<std::pair<std::string, const Tensor*>>& tensors,
                    std::map<std::string, std::string>& metadata) const;
  // Inverse of export_state. Throws DN_EFORMAT if a moment is missing or has the wrong shape.
  void import_state(const std::string& prefix, const std::map<std::string, Tensor>& tensors,
                    const std::map<std::string, std::string>& metadata);

 private:
  std::vector<Parameter*> params_;
  std::vector<Tensor> exp_avg_, exp_avg_sq_;
  AdamOptions options_;
  int64_t steps_ = 0;
};

// Data-parallel training (lib/dist): replaces every gradient of `params` by its mean over the processes,
// the same bits on every process. Called once per optimiser step, before clipping, over that optimiser's
// parameters (one fused exchange, not one per tensor).
class GradientSync {
 public:
  virtual ~GradientSync() = default;
  virtual void average(std::span<Parameter* const> params) = 0;
};

// Scales all grads so their joint L2 norm is at most max_norm (torch.nn.utils.clip_grad_norm_, with its
// 1e-6 in the denominator). Returns the norm before clipping. With a sync, the gradients are first
// averaged over the processes (sync->average): every optimiser step of a learner goes through here.
double clip_grad_norm(std::span<Parameter* const> params, double max_norm, GradientSync* sync = nullptr);

}  // namespace dn::nn
