#include "model/world_model.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/error.h"
#include "nn/distributions.h"

namespace dn::model {

using nn::Var;

WorldModel::WorldModel(const WorldModelConfig& c, Rng& init) : config_(c) {
  const LatentSizes& s = c.sizes;
  encoder_ = std::make_unique<Encoder>(c.image_size, c.cnn_depth, c.embedding_size, init, c.conv_style);
  transition_ = std::make_unique<Transition>(s, c.action_dim, c.embedding_size, c.min_std, init);
  decoder_ = std::make_unique<Decoder>(c.image_size, s.full_feature(), c.decoder_hidden, c.cnn_depth, init, 3, c.conv_style);
  reward_x_ = std::make_unique<nn::MLP>(s.x_feature(), std::vector<int64_t>{c.reward_hidden, c.reward_hidden}, 1, init);
  if (s.has_y())
    reward_y_ = std::make_unique<nn::MLP>(s.y_feature(), std::vector<int64_t>{c.reward_hidden, c.reward_hidden}, 1, init);
  register_module("encoder", *encoder_);
  register_module("transition", *transition_);
  register_module("decoder", *decoder_);
  register_module("reward_x", *reward_x_);
  if (reward_y_) register_module("reward_y", *reward_y_);
}

Var WorldModel::reward_x(Var x_features) const { return (*reward_x_)(x_features); }
Var WorldModel::reward_y(Var y_features) const { return (*reward_y_)(y_features); }

std::vector<nn::Parameter*> WorldModel::imagination_parameters() const {
  std::vector<nn::Parameter*> params = transition_->x_prior_parameters();
  for (nn::Parameter* p : reward_x_->parameters()) params.push_back(p);
  return params;
}

namespace {

// mean over (t, b) of the per-element KL, with free nats clamped per element when fn > 0.
Var kl_mean(Var kl, double free_nats) { return nn::mean(free_nats > 0 ? nn::clamp_min(kl, static_cast<float>(free_nats)) : kl); }

}  // namespace

ObserveResult WorldModel::observe(nn::Tape& tape, const SequenceBatch& batch, Rng& rng) const {
  const int64_t T = batch.time, B = batch.batch, S = config_.image_size, A = config_.action_dim;
  const LatentSizes& sizes = config_.sizes;
  if (static_cast<int64_t>(batch.images.size()) != T * B * 3 * S * S || static_cast<int64_t>(batch.actions.size()) != T * B * A ||
      static_cast<int64_t>(batch.rewards.size()) != T * B)
    fail(DN_EINVAL, "world model: batch arrays do not match time x batch");

  // Referenced, not copied: the batch outlives the update (see observe's contract in world_model.h).
  const Var images = tape.external(nn::Shape{T * B, 3, S, S}, batch.images);
  const Var actions = tape.constant(nn::Shape{T, B, A}, batch.actions);
  const Var rewards = tape.constant(nn::Shape{T * B, 1}, batch.rewards);
  const Var embeddings = nn::reshape((*encoder_)(images), nn::Shape{T, B, config_.embedding_size});

  ObserveResult out;
  std::vector<Var> kl_x, kl_y, kl_z;
  LatentState state = transition_->initial_state(tape, B);
  StepDistributions d;
  const double balance = config_.kl.balance;
  auto kl = [&](const Gaussian& post, const Gaussian& prior) {
    if (balance <= 0) return nn::normal_kl_sum(post.mean, post.std, prior.mean, prior.std);
    const Var to_prior = nn::normal_kl_sum(tape.detach(post.mean), tape.detach(post.std), prior.mean, prior.std);
    const Var to_post = nn::normal_kl_sum(post.mean, post.std, tape.detach(prior.mean), tape.detach(prior.std));
    return to_prior * static_cast<float>(balance) + to_post * static_cast<float>(1.0 - balance);
  };
  for (int64_t t = 0; t < T; ++t) {
    state = transition_->observe_step(state, nn::select(actions, 0, t), nn::select(embeddings, 0, t), rng, d);
    out.posteriors.push_back(state);
    kl_x.push_back(kl(d.post_x, d.prior_x));
    if (sizes.has_y()) kl_y.push_back(kl(d.post_y, d.prior_y));
    if (sizes.has_z()) kl_z.push_back(kl(d.post_z, d.prior_z));
  }

  // Features of every (t, b), time-major, for the decoder and the reward heads.
  std::vector<Var> full, xf, yf;
  for (const auto& s : out.posteriors) {
    full.push_back(full_feature(s));
    xf.push_back(x_feature(s));
    if (sizes.has_y()) yf.push_back(y_feature(s));
  }
  const Var decoded = (*decoder_)(nn::concat(full, 0));
  const Var reward_x_part = (*reward_x_)(nn::concat(xf, 0));
  Var predicted_reward = reward_x_part;
  if (sizes.has_y()) predicted_reward = predicted_reward + (*reward_y_)(nn::concat(yf, 0));

  // -log N(o; mu, 1) summed over pixels, -log N(r; r_x + r_y, 1), averaged over (t, b), constants included.
  const double log_2pi = std::log(2.0 * std::numbers::pi);
  const double pixels = 3.0 * S * S;
  const Var obs_sq = nn::squared_distance(decoded, images);
  const Var obs_nll = obs_sq * static_cast<float>(0.5 / (T * B)) + static_cast<float>(0.5 * pixels * log_2pi);
  const Var rew_sq = nn::mean(nn::square(predicted_reward - rewards));
  const Var reward_nll = rew_sq * 0.5f + static_cast<float>(0.5 * log_2pi);

  const KlWeights& w = config_.kl;
  const Var klx = nn::stack(kl_x, 0);
  const double beta_fn = w.beta_free_nats_x < 0 ? w.beta_x : w.beta_free_nats_x;
  // A reward scale above 1 makes the shared representation pay for reward-relevant detail (a thin finger
  // over a small target) that the summed pixel loss alone buys late. At 1 no op is added (same bytes).
  const Var weighted_reward_nll = config_.reward_scale == 1.0f ? reward_nll : reward_nll * config_.reward_scale;
  Var loss = obs_nll + weighted_reward_nll + kl_mean(klx, w.free_nats_x) * static_cast<float>(w.alpha * beta_fn);
  if (beta_fn < w.beta_x) loss = loss + nn::mean(klx) * static_cast<float>(w.alpha * (w.beta_x - beta_fn));
  Var kly, klz;
  if (sizes.has_y()) {
    kly = nn::stack(kl_y, 0);
    loss = loss + kl_mean(kly, w.free_nats_y) * static_cast<float>(w.alpha * w.beta_y);
  }
  if (sizes.has_z()) {
    klz = nn::stack(kl_z, 0);
    loss = loss + kl_mean(klz, w.free_nats_z) * static_cast<float>(w.alpha * w.beta_z);
  }
  out.loss = loss;
  out.terms.total = loss.item();
  out.terms.obs_nll = obs_nll.item();
  out.terms.reward_nll = reward_nll.item();
  out.terms.obs_mse = obs_sq.item() / (T * B * pixels);
  out.terms.reward_mse = rew_sq.item();
  double x_sq = 0;
  for (int64_t i = 0; i < T * B; ++i) {
    const double e = reward_x_part.data()[i] - batch.rewards[static_cast<size_t>(i)];
    x_sq += e * e;
  }
  out.terms.reward_x_mse = x_sq / static_cast<double>(T * B);
  out.terms.kl_x = nn::mean(klx).item();
  if (sizes.has_y()) out.terms.kl_y = nn::mean(kly).item();
  if (sizes.has_z()) out.terms.kl_z = nn::mean(klz).item();
  return out;
}

void frames_to_model_input(const uint8_t* frames, int64_t count, int size, float* out) {
  const int64_t plane = static_cast<int64_t>(size) * size;
  for (int64_t n = 0; n < count; ++n) {
    const uint8_t* src = frames + n * plane * 3;
    float* dst = out + n * plane * 3;
    for (int64_t p = 0; p < plane; ++p)
      for (int c = 0; c < 3; ++c) dst[c * plane + p] = static_cast<float>(src[p * 3 + c]) / 255.0f - 0.5f;
  }
}

void model_output_to_frames(const float* images, int64_t count, int64_t channels, int size, float offset, uint8_t* frames) {
  const int64_t plane = static_cast<int64_t>(size) * size;
  for (int64_t n = 0; n < count; ++n)
    for (int64_t ch = 0; ch < 3; ++ch) {
      const float* src = images + (n * channels + (channels == 1 ? 0 : ch)) * plane;
      for (int64_t p = 0; p < plane; ++p) {
        const float value = std::round((src[p] + offset) * 255.0f);
        frames[(n * plane + p) * 3 + ch] = static_cast<uint8_t>(std::clamp(value, 0.0f, 255.0f));
      }
    }
}

}  // namespace dn::model
