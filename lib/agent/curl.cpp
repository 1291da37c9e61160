#include "agent/curl.h"

#include <algorithm>
#include <limits>

namespace dn::agent {

using nn::Var;

Var bilinear_info_nce(Var anchors, Var w, Var keys) {
  nn::Tape& tape = *anchors.tape;
  const int64_t B = anchors.shape()[0];
  const Var logits = nn::linear(nn::matmul(anchors, w), keys, Var{});  // (anchors W) keys^T: [B, B]
  // log-sum-exp per row around its maximum (a constant: the softmax is shift-invariant).
  std::vector<float> row_max(static_cast<size_t>(B)), eye(static_cast<size_t>(B * B), 0.0f);
  for (int64_t i = 0; i < B; ++i) {
    row_max[static_cast<size_t>(i)] = *std::max_element(logits.data() + i * B, logits.data() + (i + 1) * B);
    eye[static_cast<size_t>(i * B + i)] = 1.0f;
  }
  const Var shifted = logits - tape.constant(nn::Shape{B, 1}, row_max);
  const Var log_sum_exp = nn::log(nn::sum(nn::exp(shifted), 1));              // [B]
  const Var own = nn::sum(shifted * tape.constant(nn::Shape{B, B}, eye), 1);  // the positive's logit, shifted
  return nn::mean(log_sum_exp - own);
}

Curl::Curl(int64_t action_dim, const CurlConfig& c, Rng& init) : PixelSac(action_dim, c, init), curl_(c) {
  w_ = std::make_unique<nn::Parameter>();
  w_->name = "value";
  w_->value = nn::Tensor(nn::Shape{c.feature_dim, c.feature_dim});
  w_->grad = nn::Tensor(nn::Shape{c.feature_dim, c.feature_dim});
  for (int64_t i = 0; i < w_->value.numel(); ++i) w_->value[i] = static_cast<float>(init.uniform());  // torch.rand
  encoder_opt_ = adam(encoder_parameters(), c.encoder_lr);
  curl_encoder_opt_ = adam(encoder_parameters(), c.encoder_lr);
  curl_w_opt_ = adam({w_.get()}, c.encoder_lr);
}

model::Metrics Curl::update(nn::Tape& tape, const PolicyBatch& batch, Rng& rng) {
  check_batch(batch, "CURL");
  const int64_t B = batch.batch, k = updates();
  crop_batch(batch, 2, rng);  // crops 0: anchors (the RL observations), 1: positives, 2: next observations
  const float a = alpha();
  model::Metrics m;
  tape.clear();
  critic_step(tape, crops(tape, 0), crops(tape, 2), batch, a, rng, m);
  tape.clear();
  // The actor step's conv forward of the anchors also serves the contrastive loss below (on the same
  // tape): the encoder has not stepped since.
  Var anchors;
  actor_step(actor_step_due(k), tape, crops(tape, 0), a, rng, m, &anchors);
  m.push_back({"policy/alpha", a});
  if (target_step_due(k)) update_targets();

  // Contrastive: anchors through the critic encoder, positives through the key (target) encoder.
  if (!anchors.valid()) {
    tape.clear();
    anchors = critic_features(crops(tape, 0), false);
  }
  const Var keys = tape.detach(target_features(crops(tape, 1)));
  const Var loss = bilinear_info_nce(anchors, tape.param(*w_), keys);
  encoder_opt_->zero_grad();
  curl_w_opt_->zero_grad();
  tape.backward(loss);
  const double inf = std::numeric_limits<double>::infinity();
  nn::clip_grad_norm(encoder_opt_->parameters(), inf, gradient_sync_);
  nn::clip_grad_norm(curl_w_opt_->parameters(), inf, gradient_sync_);
  encoder_opt_->step();
  if (curl_.double_contrastive_step) curl_encoder_opt_->step();  // the same gradients, its own moments
  curl_w_opt_->step();
  // How often the positive has the row's largest logit (a crude read of the contrastive task).
  const Var logits = nn::linear(nn::matmul(anchors, tape.param(*w_)), keys, Var{});
  int64_t hits = 0;
  for (int64_t i = 0; i < B; ++i) {
    const float* row = logits.data() + i * B;
    hits += std::max_element(row, row + B) - row == i;
  }
  m.push_back({"policy/curl_loss", loss.item()});
  m.push_back({"policy/curl_accuracy", static_cast<double>(hits) / static_cast<double>(B)});
  tape.clear();
  return m;
}

std::vector<std::pair<std::string, std::vector<nn::Parameter*>>> Curl::extra_groups() const { return {{"bilinear", {w_.get()}}}; }

std::vector<std::pair<std::string, nn::Adam*>> Curl::extra_optimizers() {
  return {{"encoder_opt", encoder_opt_.get()}, {"curl_encoder_opt", curl_encoder_opt_.get()}, {"curl_w_opt", curl_w_opt_.get()}};
}

}  // namespace dn::agent
