// Finite-difference gradient checks for tests/nn. The analytic gradient of L = sum(f(params) * R), R a
// fixed random weight, is compared with central differences of L evaluated in double from float
// forward passes. Default tolerance: |analytic - numeric| <= atol + rtol * max(|analytic|, |numeric|)
// with eps 1e-2, rtol 1e-2, atol 2e-3 (float32 rounding of the forward pass dominates the error).
#pragma once

#include <doctest/doctest.h>

#include <cmath>
#include <functional>
#include <memory>
#include <vector>

#include "core/error.h"
#include "core/rng.h"
#include "nn/ops.h"

namespace dn::nn::test {

struct GradCheckOptions {
  double eps = 1e-2;
  double rtol = 1e-2;
  double atol = 2e-3;
};

inline std::unique_ptr<Parameter> random_param(const Shape& shape, Rng& rng, double lo = -1.0, double hi = 1.0,
                                               const char* name = "p") {
  auto p = std::make_unique<Parameter>();
  p->name = name;
  p->value = Tensor(shape);
  p->grad = Tensor(shape);
  for (float& v : p->value.span()) v = static_cast<float>(rng.uniform(lo, hi));
  return p;
}

inline Tensor random_tensor(const Shape& shape, Rng& rng, double lo = -1.0, double hi = 1.0) {
  Tensor t(shape);
  for (float& v : t.span()) v = static_cast<float>(rng.uniform(lo, hi));
  return t;
}

// Returns the number of mismatching gradient entries (reported through doctest as they are found).
inline int check_gradients(const std::vector<Parameter*>& params, const std::function<Var(Tape&)>& f,
                           GradCheckOptions opt = {}, uint64_t seed = 7) {
  Tape tape;
  Var out = f(tape);
  Rng rng(seed);
  const Tensor weights = random_tensor(out.shape(), rng);
  for (Parameter* p : params) p->grad.fill(0.0f);
  tape.backward(sum(out * tape.constant(weights)));
  std::vector<Tensor> analytic;
  for (Parameter* p : params) analytic.push_back(p->grad);

  const auto loss = [&] {
    tape.clear();
    const Var y = f(tape);
    double l = 0.0;
    for (int64_t i = 0; i < y.numel(); ++i) l += static_cast<double>(y.data()[i]) * weights[i];
    return l;
  };
  int failures = 0;
  for (size_t k = 0; k < params.size(); ++k) {
    Parameter& p = *params[k];
    for (int64_t i = 0; i < p.value.numel(); ++i) {
      const float v = p.value[i];
      p.value[i] = static_cast<float>(v + opt.eps);
      const double up = loss();
      p.value[i] = static_cast<float>(v - opt.eps);
      const double down = loss();
      p.value[i] = v;
      const double numeric = (up - down) / (2.0 * opt.eps);
      const double a = analytic[k][i];
      if (std::abs(a - numeric) > opt.atol + opt.rtol * std::max(std::abs(a), std::abs(numeric))) {
        if (++failures <= 5)
          FAIL_CHECK("gradient of " << p.name << "[" << i << "]: analytic " << a << ", numeric " << numeric);
      }
    }
  }
  CHECK(failures == 0);
  return failures;
}

}  // namespace dn::nn::test
