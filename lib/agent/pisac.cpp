#include "agent/pisac.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.h"
#include "nn/distributions.h"

namespace dn::agent {

using nn::Var;

namespace {

// Glorot (Xavier) uniform: U(-sqrt(6 / (fan_in + fan_out)), +), Keras' default kernel initialiser.
void glorot_uniform(nn::Tensor& w, int64_t fan_in, int64_t fan_out, Rng& init) {
  const double limit = std::sqrt(6.0 / static_cast<double>(fan_in + fan_out));
  for (int64_t i = 0; i < w.numel(); ++i) w[i] = static_cast<float>(init.uniform(-limit, limit));
}

void glorot_linear(nn::Linear& l, Rng& init) {
  const nn::Shape& s = l.weight.value.shape();  // [out, in]
  glorot_uniform(l.weight.value, s[1], s[0], init);
  if (l.bias) l.bias->value.fill(0.0f);
}

// VarianceScaling(scale, fan_in, truncated normal): N(0, scale / fan_in) cut at 2 std (TF's correction 0.8796).
void variance_scaling(nn::Linear& l, double scale, Rng& init) {
  const int64_t fan_in = l.weight.value.shape()[1];
  const double std = std::sqrt(scale / static_cast<double>(fan_in)) / 0.87962566103423978;
  for (int64_t i = 0; i < l.weight.value.numel(); ++i) {
    double z;
    do z = init.normal(); while (std::fabs(z) > 2.0);
    l.weight.value[i] = static_cast<float>(z * std);
  }
  if (l.bias) l.bias->value.fill(0.0f);
}

std::unique_ptr<nn::MLP> glorot_mlp(int64_t in, const std::vector<int64_t>& hidden, int64_t out, Rng& init) {
  Rng scratch(0);
  auto net = std::make_unique<nn::MLP>(in, hidden, out, scratch, nn::MlpActivation::relu);
  for (const auto& layer : net->layers()) glorot_linear(*layer, init);
  return net;
}

// Pairwise squared distances |a_i - b_j|^2 of rows [B, D] x [B, D] -> [B, B].
Var pairwise_squared(Var a, Var b) {
  const int64_t B = a.shape()[0];
  return nn::sum(nn::square(a), 1, true) + nn::reshape(nn::sum(nn::square(b), 1), nn::Shape{1, B}) -
         nn::linear(a, b, Var{}) * 2.0f;
}

Var half_squared_rows(Var a, Var b) { return nn::sum(nn::square(a - b), 1) * 0.5f; }  // [B]

}  // namespace

FilterResponseNorm::FilterResponseNorm(int64_t channels, float eps)
    : gamma_(register_parameter("gamma", nn::Shape{channels})),
      beta_(register_parameter("beta", nn::Shape{channels})),
      tau_(register_parameter("tau", nn::Shape{channels})),
      eps_(eps) {
  gamma_.value.fill(1.0f);
}

Var FilterResponseNorm::operator()(Var x) const {
  nn::Tape& t = *x.tape;
  return nn::filter_response_norm(x, t.param(gamma_), t.param(beta_), t.param(tau_), eps_);
}

Var ceb_loss(Var z, Var loc_e, Var loc_b, Var loc_b1, double beta, double smoothing) {
  nn::Tape& tape = *z.tape;
  const int64_t B = z.shape()[0];
  const Var log_e = -half_squared_rows(z, loc_e);  // log e(z | x0) up to its constant
  const Var i_c = half_squared_rows(z, loc_b) + log_e;
  const Var i_c1 = half_squared_rows(z, loc_b1) + log_e;
  // I_yz: log softmax over the batch of log b(z_i | y_j), at j = i, plus log B; the row maximum taken out.
  const Var logits = pairwise_squared(z, loc_b) * -0.5f;  // [B, B]
  std::vector<float> row_max(static_cast<size_t>(B)), eye(static_cast<size_t>(B * B), 0.0f);
  for (int64_t i = 0; i < B; ++i) {
    float m = logits.data()[i * B];
    for (int64_t j = 1; j < B; ++j) m = std::max(m, logits.data()[i * B + j]);
    row_max[static_cast<size_t>(i)] = m;
    eye[static_cast<size_t>(i * B + i)] = 1.0f;
  }
  const Var shifted = logits - tape.constant(nn::Shape{B, 1}, row_max);
  const Var own = nn::sum(shifted * tape.constant(nn::Shape{B, B}, eye), 1);
  const Var i_yz = own - nn::log(nn::sum(nn::exp(shifted), 1)) + static_cast<float>(std::log(static_cast<double>(B)));
  return nn::mean(i_c * static_cast<float>(beta) - i_yz + i_c1 * static_cast<float>(smoothing * beta));
}

class Pisac::Encoder : public nn::Module {
 public:
  Encoder(const PisacConfig& c, Rng& init) {
    Rng scratch(0);
    for (int64_t l = 0; l < c.conv_layers; ++l) {
      const int64_t in = l == 0 ? 3 * c.frames : c.conv_filters;
      convs_.push_back(std::make_unique<nn::Conv2d>(in, c.conv_filters, 3, l == 0 ? 2 : 1, scratch));
      glorot_uniform(convs_.back()->weight.value, in * 9, c.conv_filters * 9, init);
      convs_.back()->bias.value.fill(0.0f);
      norms_.push_back(std::make_unique<FilterResponseNorm>(c.conv_filters));
      register_module("conv" + std::to_string(l), *convs_.back());
      register_module("frn" + std::to_string(l), *norms_.back());
    }
    const int64_t side = PixelConvTrunk::output_side(c.image_size, c.conv_layers);
    fc_ = std::make_unique<nn::Linear>(c.conv_filters * side * side, c.feature_dim, scratch);
    glorot_linear(*fc_, init);
    ln_ = std::make_unique<nn::ChannelNorm>(c.feature_dim, 1e-5f);
    register_module("fc", *fc_);
    register_module("ln", *ln_);
  }
  Var operator()(Var pixels) const {
    Var x = pixels;  // x / 255 inside the first conv's im2col
    for (size_t l = 0; l < convs_.size(); ++l) x = (*norms_[l])((*convs_[l])(x, nn::Activation::none, l == 0 ? 1.0f / 255.0f : 1.0f));
    return (*ln_)((*fc_)(nn::reshape(x, nn::Shape{x.shape()[0], x.numel() / x.shape()[0]})));
  }

 private:
  std::vector<std::unique_ptr<nn::Conv2d>> convs_;
  std::vector<std::unique_ptr<FilterResponseNorm>> norms_;
  std::unique_ptr<nn::Linear> fc_;
  std::unique_ptr<nn::ChannelNorm> ln_;
};

class Pisac::Head : public nn::Module {
 public:
  Head(int64_t in, const PisacConfig& c, Rng& init) : feature_dim_(c.feature_dim) {
    net_ = glorot_mlp(in, {c.head_hidden, c.head_hidden}, 2 * c.feature_dim, init);
    variance_scaling(*net_->layers().back(), 1e-4, init);
    norm_ = std::make_unique<nn::BatchNormTrain>(2 * c.feature_dim);
    register_module("net", *net_);
    register_module("bn", *norm_);
  }
  Var loc(Var input) const { return nn::slice((*norm_)((*net_)(input)), 1, 0, feature_dim_); }  // scale fixed at 1

 private:
  int64_t feature_dim_;
  std::unique_ptr<nn::MLP> net_;
  std::unique_ptr<nn::BatchNormTrain> norm_;
};

Pisac::Pisac(int64_t action_dim, const PisacConfig& c, Rng& init) : config_(c), action_dim_(action_dim) {
  if (action_dim < 1 || c.frames < 1 || c.feature_dim < 1 || PixelConvTrunk::output_side(c.image_size, c.conv_layers) < 1)
    fail(DN_EINVAL, "PI-SAC: bad sizes (image " + std::to_string(c.image_size) + ")");
  target_entropy_ = -0.5 * static_cast<double>(action_dim);  // H = -A / 2 (PI-SAC's gin)
  // Draw order: the encoder, the forward head, the backward head, the actor, Q1, Q2.
  encoder_ = std::make_unique<Encoder>(c, init);
  forward_head_ = std::make_unique<Head>(c.feature_dim + 3 * action_dim, c, init);
  backward_head_ = std::make_unique<Head>(c.feature_dim + 3, c, init);
  actor_ = glorot_mlp(c.feature_dim, {c.hidden, c.hidden}, 2 * action_dim, init);
  q1_ = glorot_mlp(c.feature_dim + action_dim, {c.hidden, c.hidden}, 1, init);
  q2_ = glorot_mlp(c.feature_dim + action_dim, {c.hidden, c.hidden}, 1, init);
  Rng unused(0);
  encoder_target_ = std::make_unique<Encoder>(c, unused);
  encoder_backward_ = std::make_unique<Encoder>(c, unused);
  q1_target_ = glorot_mlp(c.feature_dim + action_dim, {c.hidden, c.hidden}, 1, unused);
  q2_target_ = glorot_mlp(c.feature_dim + action_dim, {c.hidden, c.hidden}, 1, unused);
  copy_values(*encoder_, *encoder_target_);
  copy_values(*encoder_, *encoder_backward_);
  copy_values(*q1_, *q1_target_);
  copy_values(*q2_, *q2_target_);
  log_alpha_ = make_log_alpha(1.0);  // log alpha starts at 0
  const auto adam = [&](std::vector<nn::Parameter*> params) {
    return std::make_unique<nn::Adam>(std::move(params), nn::AdamOptions{.lr = c.lr, .eps = c.adam_eps});
  };
  q1_opt_ = adam(q1_->parameters());
  q2_opt_ = adam(q2_->parameters());
  critic_encoder_opt_ = adam(encoder_->parameters());
  actor_opt_ = adam(actor_->parameters());
  alpha_opt_ = adam({log_alpha_.get()});
  ceb_encoder_opt_ = adam(encoder_->parameters());
  ceb_heads_opt_ = adam(forward_head_->parameters());
  ceb_backward_head_opt_ = adam(backward_head_->parameters());
}

Pisac::~Pisac() = default;

model::Gaussian Pisac::policy(Var features) const {
  const auto halves = nn::chunk((*actor_)(features), 2, 1);
  return {halves[0], nn::exp(halves[1])};  // std = exp(raw), not clipped (PI-SAC's actor)
}

Var Pisac::q_value(const nn::MLP& q, Var features, Var action) const {
  return nn::reshape(q(nn::concat({features, action}, 1)), nn::Shape{features.shape()[0]});
}

model::Gaussian Pisac::action_distribution(Var observation) const { return policy(observation_features(observation)); }

Var Pisac::observation_features(Var observation) const {
  const int64_t N = observation.shape()[0], C = 3 * config_.frames, S = config_.image_size;
  if (observation.numel() != N * C * S * S)
    fail(DN_EINVAL, "pisac acts on stacks of " + std::to_string(C) + "x" + std::to_string(S) + "x" + std::to_string(S));
  return (*encoder_)(nn::reshape(observation, nn::Shape{N, C, S, S}));
}

std::vector<nn::Parameter*> Pisac::observation_feature_parameters() const { return encoder_->parameters(); }

model::Metrics Pisac::update(nn::Tape& tape, const PolicyBatch& batch, Rng& rng) {
  if (!batch.pixels || batch.time != 5 || !batch.actions || !batch.rewards || batch.batch < 2)
    fail(DN_EINVAL, "PI-SAC trains on windows of 5 stacked steps (train.chunk_length = 5) of at least 2 samples");
  const PisacConfig& c = config_;
  const int64_t B = batch.batch, A = action_dim_, C = 3 * c.frames, S = c.image_size;
  const size_t stack = static_cast<size_t>(C * S * S);
  const int64_t k = updates();
  const double inf = std::numeric_limits<double>::infinity();
  // Rows 0 .. 4 of the window as floats; the forward encoder's actions a0 a1 a2 (rows 1 .. 3) and the
  // backward one's rewards r1 r2 r3 (rows 1 .. 3) and r2 r3 r4 (rows 2 .. 4), per sample.
  // Rows 0, 1, 3 and 4 are read (x0, x1, y0, y1); row 2 only supplies its action and reward.
  pixels_.resize(5 * B * stack);
  for (const int row : {0, 1, 3, 4})
    std::copy_n(batch.pixels + row * B * stack, B * stack, pixels_.begin() + row * B * stack);
  const auto frames = [&](int row) {
    return tape.external(nn::Shape{B, C, S, S}, std::span<const float>(pixels_.data() + row * B * stack, B * stack));
  };
  window_actions_.resize(static_cast<size_t>(B * 3 * A));
  window_rewards_.resize(static_cast<size_t>(2 * B * 3));
  for (int64_t b = 0; b < B; ++b)
    for (int64_t t = 0; t < 3; ++t) {
      for (int64_t i = 0; i < A; ++i) window_actions_[static_cast<size_t>((b * 3 + t) * A + i)] = batch.actions[((t + 1) * B + b) * A + i];
      window_rewards_[static_cast<size_t>(b * 3 + t)] = batch.rewards[(t + 1) * B + b];
      window_rewards_[static_cast<size_t>(B * 3 + b * 3 + t)] = batch.rewards[(t + 2) * B + b];
    }
  model::Metrics m;
  const float alpha = static_cast<float>(std::exp(static_cast<double>(log_alpha_->value[0])));
  double q_loss = 0, actor_loss = 0, alpha_loss = 0, critic_norm = 0, actor_norm = 0;
  if (k >= c.initial_feature_steps) {
    tape.clear();
    const Var x0 = frames(0), x1 = frames(1);
    const Var action = tape.external(nn::Shape{B, A}, std::span<const float>(batch.actions + B * A, B * A));
    const Var reward = tape.external(nn::Shape{B}, std::span<const float>(batch.rewards + B, B));
    const Var f0 = (*encoder_)(x0);
    const Var f0_before = tape.detach(f0);  // the actor's input: features from before the critic step
    Var target;
    {
      const model::Gaussian next = policy(tape.detach((*encoder_)(x1)));
      const Var u = nn::normal_rsample(next.mean, next.std, rng);
      const Var log_pi = nn::tanh_normal_log_prob_sum(u, next.mean, next.std);
      const Var a = nn::tanh(u);
      const Var f = (*encoder_target_)(x1);
      target = tape.detach(reward + (minimum(q_value(*q1_target_, f, a), q_value(*q2_target_, f, a)) - log_pi * alpha) *
                                        static_cast<float>(c.discount));
    }
    const Var loss = (nn::mean(nn::square(q_value(*q1_, f0, action) - target)) + nn::mean(nn::square(q_value(*q2_, f0, action) - target))) * 0.5f;
    for (nn::Adam* o : {q1_opt_.get(), q2_opt_.get(), critic_encoder_opt_.get()}) o->zero_grad();
    tape.backward(loss);
    double sq = 0;
    for (nn::Adam* o : {q1_opt_.get(), q2_opt_.get(), critic_encoder_opt_.get()}) {
      const double n = nn::clip_grad_norm(o->parameters(), inf, gradient_sync_);
      sq += n * n;
    }
    critic_norm = std::sqrt(sq);
    for (nn::Adam* o : {q1_opt_.get(), q2_opt_.get(), critic_encoder_opt_.get()}) o->step();
    q_loss = loss.item();
    // Actor (its variables only) through the updated Q nets, on the features from before the critic step.
    const model::Gaussian pi = policy(f0_before);
    const Var u = nn::normal_rsample(pi.mean, pi.std, rng);
    const Var log_pi = nn::tanh_normal_log_prob_sum(u, pi.mean, pi.std);
    const Var a = nn::tanh(u);
    Var a_loss;
    {
      const std::vector<nn::Parameter*> q = parameters_of({q1_.get(), q2_.get()});
      const nn::FreezeGuard freeze(q);
      a_loss = nn::mean(log_pi * alpha - minimum(q_value(*q1_, f0_before, a), q_value(*q2_, f0_before, a)));
      actor_opt_->zero_grad();
      tape.backward(a_loss);
    }
    actor_norm = nn::clip_grad_norm(actor_opt_->parameters(), inf, gradient_sync_);
    actor_opt_->step();
    actor_loss = a_loss.item();
    const Var t_loss = nn::mean(tape.param(*log_alpha_) * tape.detach(-log_pi - static_cast<float>(target_entropy_)));
    alpha_opt_->zero_grad();
    tape.backward(t_loss);
    nn::clip_grad_norm(alpha_opt_->parameters(), inf, gradient_sync_);
    alpha_opt_->step();
    alpha_loss = t_loss.item();
    polyak_update(*q1_, *q1_target_, c.tau);
    polyak_update(*q2_, *q2_target_, c.tau);
    polyak_update(*encoder_, *encoder_target_, c.tau);
  }
  m.push_back({"policy/q_loss", q_loss});
  m.push_back({"policy/actor_loss", actor_loss});
  m.push_back({"policy/alpha_loss", alpha_loss});
  m.push_back({"policy/alpha", alpha});
  m.push_back({"grad_norm/critic", critic_norm});
  m.push_back({"grad_norm/actor", actor_norm});

  // CEB.
  tape.clear();
  const Var a0 = tape.external(nn::Shape{B, 3 * A}, window_actions_);
  const Var r0 = tape.external(nn::Shape{B, 3}, std::span<const float>(window_rewards_.data(), B * 3));
  const Var r1 = tape.external(nn::Shape{B, 3}, std::span<const float>(window_rewards_.data() + B * 3, B * 3));
  const Var loc_e = forward_head_->loc(nn::concat({(*encoder_)(frames(0)), a0}, 1));
  const Var z = loc_e + nn::standard_normal(tape, loc_e.shape(), rng);
  const Var loc_b = backward_head_->loc(nn::concat({tape.detach((*encoder_backward_)(frames(3))), r0}, 1));
  const Var loc_b1 = backward_head_->loc(nn::concat({tape.detach((*encoder_backward_)(frames(4))), r1}, 1));
  const Var loss = ceb_loss(z, loc_e, loc_b, loc_b1, c.beta, c.smoothing);
  for (nn::Adam* o : {ceb_encoder_opt_.get(), ceb_heads_opt_.get(), ceb_backward_head_opt_.get()}) o->zero_grad();
  tape.backward(loss);
  double ceb_sq = 0;
  for (nn::Adam* o : {ceb_encoder_opt_.get(), ceb_heads_opt_.get(), ceb_backward_head_opt_.get()}) {
    const double n = nn::clip_grad_norm(o->parameters(), inf, gradient_sync_);
    ceb_sq += n * n;
    o->step();
  }
  polyak_update(*encoder_, *encoder_backward_, c.tau_backward);
  m.push_back({"policy/ceb_loss", loss.item()});
  m.push_back({"grad_norm/ceb", std::sqrt(ceb_sq)});
  tape.clear();
  return m;
}

std::vector<std::pair<std::string, std::vector<nn::Parameter*>>> Pisac::parameter_groups() const {
  return {{"encoder", encoder_->parameters()},
          {"encoder_target", encoder_target_->parameters()},
          {"encoder_backward", encoder_backward_->parameters()},
          {"forward_head", forward_head_->parameters()},
          {"backward_head", backward_head_->parameters()},
          {"actor", actor_->parameters()},
          {"q1", q1_->parameters()},
          {"q2", q2_->parameters()},
          {"q1_target", q1_target_->parameters()},
          {"q2_target", q2_target_->parameters()},
          {"log_alpha", {log_alpha_.get()}}};
}

std::vector<std::pair<std::string, nn::Adam*>> Pisac::optimizers() {
  return {{"q1_opt", q1_opt_.get()},           {"q2_opt", q2_opt_.get()},
          {"critic_encoder_opt", critic_encoder_opt_.get()}, {"actor_opt", actor_opt_.get()},
          {"alpha_opt", alpha_opt_.get()},     {"ceb_encoder_opt", ceb_encoder_opt_.get()},
          {"ceb_forward_head_opt", ceb_heads_opt_.get()},    {"ceb_backward_head_opt", ceb_backward_head_opt_.get()}};
}

}  // namespace dn::agent
