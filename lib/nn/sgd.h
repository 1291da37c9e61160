// SGD with momentum and L2 weight decay, as torch.optim.SGD (dampening 0, not Nesterov): the optimiser of
// the Alignment + Uniformity contrastive recipe (Wang & Isola 2020, its STL-10 example).
#pragma once

#include <vector>

#include "nn/tape.h"

namespace dn::nn {

struct SgdOptions {
  double lr = 0.1;
  double momentum = 0.0;
  double weight_decay = 0.0;  // g += weight_decay * param before the momentum buffer
};

class Sgd {
 public:
  Sgd(std::vector<Parameter*> params, SgdOptions options);

  void zero_grad();
  // One update: g' = g + wd p; buf = g' on the first step, momentum buf + g' after; p -= lr buf
  // (momentum 0: p -= lr g').
  void step();

  void set_lr(double lr) { options_.lr = lr; }
  const SgdOptions& options() const { return options_; }
  int64_t steps() const { return steps_; }

 private:
  std::vector<Parameter*> params_;
  std::vector<Tensor> momentum_;
  SgdOptions options_;
  int64_t steps_ = 0;
};

}  // namespace dn::nn
