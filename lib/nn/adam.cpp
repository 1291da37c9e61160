#include "nn/adam.h"

#include <cmath>
#include <algorithm>
#include <cstdlib>

#include "core/error.h"
#include "nn/threads.h"

namespace dn::nn {

Adam::Adam(std::vector<Parameter*> params, AdamOptions options) : params_(std::move(params)), options_(options) {
  for (Parameter* p : params_) {
    if (!(p->grad.shape() == p->value.shape())) p->grad = Tensor(p->value.shape());
    exp_avg_.emplace_back(p->value.shape());
    exp_avg_sq_.emplace_back(p->value.shape());
  }
}

void zero_grads(std::span<Parameter* const> params) {
  for (Parameter* p : params) {
    float* g = p->grad.data();
    const int64_t n = p->grad.numel();
#pragma omp parallel for schedule(static) if (n >= kParallelGrain)
    for (int64_t i = 0; i < n; ++i) g[i] = 0.0f;
  }
}

void Adam::zero_grad() { zero_grads(params_); }

void Adam::step() {
  ++steps_;
  const double b1 = options_.beta1, b2 = options_.beta2;
  const double correction1 = 1.0 - std::pow(b1, static_cast<double>(steps_));
  const double correction2_sqrt = std::sqrt(1.0 - std::pow(b2, static_cast<double>(steps_)));
  const float step_size = static_cast<float>(options_.lr / correction1);
  const float fb1 = static_cast<float>(b1), fb2 = static_cast<float>(b2);
  const float inv_c2 = static_cast<float>(1.0 / correction2_sqrt), eps = static_cast<float>(options_.eps);
  const float wd = static_cast<float>(options_.weight_decay);
  for (size_t k = 0; k < params_.size(); ++k) {
    float* w = params_[k]->value.data();
    const float* g = params_[k]->grad.data();
    float* m = exp_avg_[k].data();
    float* v = exp_avg_sq_[k].data();
    const int64_t n = params_[k]->value.numel();
    // Each element alone: threaded for long tensors, the split changes no value.
    if (wd == 0.0f) {
#pragma omp parallel for schedule(static) if (n >= kParallelGrain)
      for (int64_t i = 0; i < n; ++i) {
        m[i] = fb1 * m[i] + (1.0f - fb1) * g[i];
        v[i] = fb2 * v[i] + (1.0f - fb2) * g[i] * g[i];
        w[i] -= step_size * m[i] / (std::sqrt(v[i]) * inv_c2 + eps);
      }
    } else {
      // torch.optim.Adam: grad = grad.add(param, alpha=weight_decay), the param's value before this step
#pragma omp parallel for schedule(static) if (n >= kParallelGrain)
      for (int64_t i = 0; i < n; ++i) {
        const float gi = g[i] + wd * w[i];
        m[i] = fb1 * m[i] + (1.0f - fb1) * gi;
        v[i] = fb2 * v[i] + (1.0f - fb2) * gi * gi;
        w[i] -= step_size * m[i] / (std::sqrt(v[i]) * inv_c2 + eps);
      }
    }
  }
}

void Adam::export_state(const std::string& prefix, std::vector<std::pair<std::string, const Tensor*>>& tensors,
                        std::map<std::string, std::string>& metadata) const {
  for (size_t k = 0; k < params_.size(); ++k) {
    tensors.emplace_back(prefix + "exp_avg." + params_[k]->name, &exp_avg_[k]);
    tensors.emplace_back(prefix + "exp_avg_sq." + params_[k]->name, &exp_avg_sq_[k]);
  }
  metadata[prefix + "step"] = std::to_string(steps_);
}

void Adam::import_state(const std::string& prefix, const std::map<std::string, Tensor>& tensors,
                        const std::map<std::string, std::string>& metadata) {
  const auto step = metadata.find(prefix + "step");
  if (step == metadata.end()) fail(DN_EFORMAT, "optimiser state lacks metadata " + prefix + "step");
  char* end = nullptr;
  const long long steps = std::strtoll(step->second.c_str(), &end, 10);
  if (step->second.empty() || *end != '\0' || steps < 0)
    fail(DN_EFORMAT, "optimiser metadata " + prefix + "step is not a count: " + step->second);
  const auto moment = [&](const std::string& kind, const Parameter& p) -> const Tensor& {
    const std::string name = prefix + kind + p.name;
    const auto it = tensors.find(name);
    if (it == tensors.end()) fail(DN_EFORMAT, "optimiser state lacks tensor " + name);
    if (!(it->second.shape() == p.value.shape()))
      fail(DN_EFORMAT, "optimiser tensor " + name + " has shape " + it->second.shape().str() + ", parameter has " +
                           p.value.shape().str());
    return it->second;
  };
  std::vector<Tensor> m, v;
  for (const Parameter* p : params_) {
    m.push_back(moment("exp_avg.", *p));
    v.push_back(moment("exp_avg_sq.", *p));
  }
  exp_avg_ = std::move(m);
  exp_avg_sq_ = std::move(v);
  steps_ = steps;
}

double clip_grad_norm(std::span<Parameter* const> params, double max_norm, GradientSync* sync) {
  if (sync) sync->average(params);
  // The squares are summed in fixed chunks of every gradient (8 running sums each, combined in order),
  // and the chunks' sums in order: the same bits for any thread count, and the long gradients' chunks
  // spread over the threads.
  constexpr int64_t kChunk = int64_t{1} << 14;
  struct Piece {
    const float* g;
    int64_t n;
  };
  std::vector<Piece> pieces;
  int64_t total = 0;
  for (const Parameter* p : params) {
    const float* g = p->grad.data();
    const int64_t n = p->grad.numel();
    for (int64_t i = 0; i < n; i += kChunk) pieces.push_back({g + i, std::min(kChunk, n - i)});
    total += n;
  }
  std::vector<double> partial(pieces.size());
  const int64_t count = static_cast<int64_t>(pieces.size());
#pragma omp parallel for schedule(static) if (total >= kParallelGrain)
  for (int64_t k = 0; k < count; ++k) {
    const float* g = pieces[static_cast<size_t>(k)].g;
    const int64_t n = pieces[static_cast<size_t>(k)].n;
    double s[8] = {0, 0, 0, 0, 0, 0, 0, 0};
    int64_t i = 0;
    for (; i + 8 <= n; i += 8)
      for (int l = 0; l < 8; ++l) s[l] += static_cast<double>(g[i + l]) * g[i + l];
    for (; i < n; ++i) s[i % 8] += static_cast<double>(g[i]) * g[i];
    partial[static_cast<size_t>(k)] = ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]));
  }
  double sq = 0.0;
  for (double v : partial) sq += v;
  const double norm = std::sqrt(sq);
  const double coef = max_norm / (norm + 1e-6);
  if (coef < 1.0) {
    const float c = static_cast<float>(coef);
    for (Parameter* p : params) {
      float* g = p->grad.data();
      const int64_t n = p->grad.numel();
#pragma omp parallel for schedule(static) if (n >= kParallelGrain)
      for (int64_t i = 0; i < n; ++i) g[i] *= c;
    }
  }
  return norm;
}

}  // namespace dn::nn
