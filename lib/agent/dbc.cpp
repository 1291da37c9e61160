#include "agent/dbc.h"

#include <cmath>
#include <limits>
#include <numeric>

#include "core/error.h"
#include "nn/distributions.h"

namespace dn::agent {

using nn::Var;

Var huber(Var x) {
  // With c = clamp(x, -1, 1): 0.5 c^2 + (x - c) c, which is 0.5 x^2 inside and |x| - 0.5 outside, and has
  // the gradient clamp(x, -1, 1) everywhere.
  const Var c = nn::clamp(x, -1.0f, 1.0f);
  return nn::square(c) * 0.5f + (x - c) * c;
}

Var bisimulation_loss(Var h, const float* rewards, const float* mu, const float* sigma, const std::vector<int>& perm,
                      double discount) {
  nn::Tape& tape = *h.tape;
  const int64_t B = h.shape()[0], F = h.shape()[1];
  if (static_cast<int64_t>(perm.size()) != B) fail(DN_EINVAL, "bisimulation_loss: the pairing has another size than the batch");
  // h_p(i) by a permutation matrix (a gather with its gradient).
  std::vector<float> p(static_cast<size_t>(B * B), 0.0f);
  for (int64_t i = 0; i < B; ++i) p[static_cast<size_t>(i * B + perm[static_cast<size_t>(i)])] = 1.0f;
  const Var paired = nn::matmul(tape.constant(nn::Shape{B, B}, p), h);
  // The target distance per (i, dimension), values only: Huber of the reward gap plus discounted W2 proxy.
  std::vector<float> target(static_cast<size_t>(B * F));
  for (int64_t i = 0; i < B; ++i) {
    const int64_t j = perm[static_cast<size_t>(i)];
    const double dr = std::fabs(static_cast<double>(rewards[i]) - rewards[j]);
    const double r_dist = dr < 1 ? 0.5 * dr * dr : dr - 0.5;
    for (int64_t f = 0; f < F; ++f) {
      const double dm = static_cast<double>(mu[i * F + f]) - mu[j * F + f], ds = static_cast<double>(sigma[i * F + f]) - sigma[j * F + f];
      target[static_cast<size_t>(i * F + f)] = static_cast<float>(r_dist + discount * std::sqrt(dm * dm + ds * ds));
    }
  }
  return nn::mean(nn::square(huber(h - paired) - tape.constant(nn::Shape{B, F}, target)));
}

ProbabilisticTransition::ProbabilisticTransition(int64_t feature_dim, int64_t action_dim, int64_t hidden, Rng& init) {
  fc_ = std::make_unique<nn::Linear>(feature_dim + action_dim, hidden, init);
  norm_ = std::make_unique<nn::ChannelNorm>(hidden, 1e-5f);
  mu_ = std::make_unique<nn::Linear>(hidden, feature_dim, init);
  sigma_ = std::make_unique<nn::Linear>(hidden, feature_dim, init);
  register_module("fc", *fc_);
  register_module("ln", *norm_);
  register_module("fc_mu", *mu_);
  register_module("fc_sigma", *sigma_);
}

std::pair<Var, Var> ProbabilisticTransition::operator()(Var x) const {
  const Var h = nn::relu((*norm_)((*fc_)(x)));
  constexpr float lo = 1e-4f, hi = 10.0f;
  return {(*mu_)(h), nn::sigmoid((*sigma_)(h)) * (hi - lo) + lo};
}

RewardDecoder::RewardDecoder(int64_t feature_dim, int64_t hidden, Rng& init) {
  fc_ = std::make_unique<nn::Linear>(feature_dim, hidden, init);
  norm_ = std::make_unique<nn::ChannelNorm>(hidden, 1e-5f);
  out_ = std::make_unique<nn::Linear>(hidden, 1, init);
  register_module("fc", *fc_);
  register_module("ln", *norm_);
  register_module("out", *out_);
}

Var RewardDecoder::operator()(Var z) const { return (*out_)(nn::relu((*norm_)((*fc_)(z)))); }

Dbc::Dbc(int64_t action_dim, const DbcConfig& c, Rng& init) : PixelSac(action_dim, c, init), dbc_(c) {
  transition_ = std::make_unique<ProbabilisticTransition>(c.feature_dim, action_dim, c.transition_hidden, init);
  reward_ = std::make_unique<RewardDecoder>(c.feature_dim, c.transition_hidden, init);
  encoder_opt_ = adam(encoder_parameters(), c.encoder_lr);
  // One Adam over T and R in the official code; one per model here (names coincide; the same update).
  transition_opt_ = adam(transition_->parameters(), c.decoder_lr, 0.9, c.decoder_weight_decay);
  reward_opt_ = adam(reward_->parameters(), c.decoder_lr, 0.9, c.decoder_weight_decay);
}

model::Metrics Dbc::update(nn::Tape& tape, const PolicyBatch& batch, Rng& rng) {
  check_batch(batch, "DBC");
  const int64_t B = batch.batch, A = action_dim_, F = config_.feature_dim, k = updates();
  crop_batch(batch, 1, rng);  // 0: the observations, 1: the next ones (whole images when crop = image)
  const float a = alpha();
  model::Metrics m;
  tape.clear();
  critic_step(tape, crops(tape, 0), crops(tape, 1), batch, a, rng, m);

  // Transition, reward and bisimulation losses through the updated encoder, one backward.
  tape.clear();
  const Var action = tape.external(nn::Shape{B, A}, std::span<const float>(batch.actions + B * A, B * A));
  const float* rewards = batch.rewards + B;
  const Var reward = tape.external(nn::Shape{B, 1}, std::span<const float>(rewards, B));
  const Var h = critic_features(crops(tape, 0), false);
  const Var next_h = tape.detach(critic_features(crops(tape, 1), false));
  const auto [mu, sigma] = (*transition_)(nn::concat({h, action}, 1));
  const Var transition_loss = nn::mean(nn::square((mu - next_h) / sigma) * 0.5f + nn::log(sigma));
  const Var z = mu + sigma * nn::standard_normal(tape, mu.shape(), rng);
  const Var reward_loss = nn::mean(nn::square((*reward_)(z) - reward));
  std::vector<int> perm(static_cast<size_t>(B));
  std::iota(perm.begin(), perm.end(), 0);
  for (int64_t i = B - 1; i > 0; --i) std::swap(perm[static_cast<size_t>(i)], perm[rng.below(static_cast<uint64_t>(i + 1))]);
  mu_.assign(mu.data(), mu.data() + B * F);
  sigma_.assign(sigma.data(), sigma.data() + B * F);
  const Var bisim = bisimulation_loss(h, rewards, mu_.data(), sigma_.data(), perm, config_.discount);
  const Var loss = bisim * static_cast<float>(dbc_.bisim_coef) + transition_loss + reward_loss;
  for (nn::Adam* o : {encoder_opt_.get(), transition_opt_.get(), reward_opt_.get()}) o->zero_grad();
  tape.backward(loss);
  for (nn::Adam* o : {encoder_opt_.get(), transition_opt_.get(), reward_opt_.get()}) {
    nn::clip_grad_norm(o->parameters(), std::numeric_limits<double>::infinity(), gradient_sync_);
    o->step();
  }
  m.push_back({"policy/transition_loss", transition_loss.item()});
  m.push_back({"policy/reward_loss", reward_loss.item()});
  m.push_back({"policy/bisim_loss", bisim.item()});

  tape.clear();
  actor_step(actor_step_due(k), tape, crops(tape, 0), a, rng, m);
  m.push_back({"policy/alpha", a});
  if (target_step_due(k)) update_targets();
  tape.clear();
  return m;
}

std::vector<std::pair<std::string, std::vector<nn::Parameter*>>> Dbc::extra_groups() const {
  return {{"transition", transition_->parameters()}, {"reward_decoder", reward_->parameters()}};
}

std::vector<std::pair<std::string, nn::Adam*>> Dbc::extra_optimizers() {
  return {{"encoder_opt", encoder_opt_.get()}, {"transition_opt", transition_opt_.get()}, {"reward_opt", reward_opt_.get()}};
}

}  // namespace dn::agent
