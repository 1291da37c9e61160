#include "nn/sgd.h"

#include "nn/adam.h"
#include "nn/threads.h"

namespace dn::nn {

Sgd::Sgd(std::vector<Parameter*> params, SgdOptions options) : params_(std::move(params)), options_(options) {
  for (Parameter* p : params_) {
    if (!(p->grad.shape() == p->value.shape())) p->grad = Tensor(p->value.shape());
    momentum_.emplace_back(p->value.shape());
  }
}

void Sgd::zero_grad() { zero_grads(params_); }

void Sgd::step() {
  const float lr = static_cast<float>(options_.lr), mu = static_cast<float>(options_.momentum);
  const float wd = static_cast<float>(options_.weight_decay);
  const bool first = steps_ == 0;
  for (size_t k = 0; k < params_.size(); ++k) {
    float* w = params_[k]->value.data();
    const float* g = params_[k]->grad.data();
    float* buf = momentum_[k].data();
    const int64_t n = params_[k]->value.numel();
    // Each element alone: threaded for long tensors, the split changes no value.
#pragma omp parallel for schedule(static) if (n >= kParallelGrain)
    for (int64_t i = 0; i < n; ++i) {
      const float gi = g[i] + wd * w[i];
      if (mu == 0.0f) {
        w[i] -= lr * gi;
      } else {
        buf[i] = first ? gi : mu * buf[i] + gi;
        w[i] -= lr * buf[i];
      }
    }
  }
  ++steps_;
}

}  // namespace dn::nn
