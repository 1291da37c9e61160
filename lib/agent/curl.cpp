#include "agent/curl.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.h"
#include "nn/distributions.h"

namespace dn::agent {

using nn::Var;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Delta-orthogonal (SAC-AE's weight_init for convs): every tap zero but the centre, an orthogonal
// [out, in] matrix times the ReLU gain sqrt 2; zero bias.
void delta_orthogonal(nn::Conv2d& conv, Rng& init) {
  const nn::Shape& s = conv.weight.value.shape();  // [out, in, k, k]
  const int64_t out = s[0], in = s[1], k = s[2];
  nn::Tensor centre(nn::Shape{out, in});
  orthogonal_fill(centre, init);
  conv.weight.value.fill(0.0f);
  const float gain = static_cast<float>(std::sqrt(2.0));
  for (int64_t o = 0; o < out; ++o)
    for (int64_t i = 0; i < in; ++i) conv.weight.value[((o * in + i) * k + k / 2) * k + k / 2] = gain * centre[o * in + i];
  conv.bias.value.fill(0.0f);
}

SacConfig head_config(const CurlConfig& c) {
  SacConfig s;
  s.activation = nn::MlpActivation::relu;
  s.actor_kind = SacConfig::ActorKind::tanh_normal_clipped_log_std;
  s.log_std_min = c.log_std_min;
  s.log_std_max = c.log_std_max;
  s.actor_hidden = c.hidden;
  s.actor_layers = 2;
  s.init = SacConfig::Init::orthogonal;
  return s;
}

double grad_norm(std::span<nn::Parameter* const> params, nn::GradientSync* sync) {
  return nn::clip_grad_norm(params, kInf, sync);  // CURL clips nothing: averages (MPI) and measures
}

std::vector<nn::Parameter*> joined(std::initializer_list<const nn::Module*> modules) {
  std::vector<nn::Parameter*> out;
  for (const nn::Module* m : modules)
    for (nn::Parameter* p : m->parameters()) out.push_back(p);
  return out;
}

}  // namespace

PixelConvTrunk::PixelConvTrunk(int64_t in_channels, int64_t filters, int64_t layers, Rng& init) {
  if (layers < 1) fail(DN_EINVAL, "the pixel encoder needs at least one conv layer");
  Rng scratch(0);  // the PyTorch-default draws are replaced by delta-orthogonal ones
  for (int64_t l = 0; l < layers; ++l) {
    convs_.push_back(std::make_unique<nn::Conv2d>(l == 0 ? in_channels : filters, filters, 3, l == 0 ? 2 : 1, scratch));
    delta_orthogonal(*convs_.back(), init);
    register_module(std::to_string(l), *convs_.back());
  }
}

int64_t PixelConvTrunk::output_side(int64_t side, int64_t layers) {
  side = (side - 3) / 2 + 1;
  for (int64_t l = 1; l < layers; ++l) side -= 2;
  return side;
}

Var PixelConvTrunk::operator()(Var pixels) const {
  Var x = pixels * (1.0f / 255.0f);
  for (const auto& conv : convs_) x = (*conv)(x, nn::Activation::relu);
  return nn::reshape(x, nn::Shape{x.shape()[0], x.numel() / x.shape()[0]});
}

PixelFeatureHead::PixelFeatureHead(int64_t in, int64_t feature_dim, Rng& init) {
  Rng scratch(0);
  fc_ = std::make_unique<nn::Linear>(in, feature_dim, scratch);
  orthogonal_fill(fc_->weight.value, init);
  fc_->bias->value.fill(0.0f);
  norm_ = std::make_unique<nn::ChannelNorm>(feature_dim, 1e-5f);  // torch.nn.LayerNorm's eps
  register_module("fc", *fc_);
  register_module("ln", *norm_);
}

Var PixelFeatureHead::operator()(Var flat) const { return (*norm_)((*fc_)(flat)); }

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
  const Var log_sum_exp = nn::log(nn::sum(nn::exp(shifted), 1));           // [B]
  const Var own = nn::sum(shifted * tape.constant(nn::Shape{B, B}, eye), 1);  // the positive's logit, shifted
  return nn::mean(log_sum_exp - own);
}

void crop_stacks(const uint8_t* stacks, int64_t n, int64_t channels, int64_t side, int64_t crop, const int* dy,
                 const int* dx, float* out) {
  for (int64_t s = 0; s < n; ++s) {
    if (dy[s] < 0 || dx[s] < 0 || dy[s] + crop > side || dx[s] + crop > side)
      fail(DN_EINVAL, "crop_stacks: offset outside the image");
    for (int64_t c = 0; c < channels; ++c) {
      const uint8_t* plane = stacks + (s * channels + c) * side * side;
      float* dst = out + (s * channels + c) * crop * crop;
      for (int64_t y = 0; y < crop; ++y) {
        const uint8_t* row = plane + (y + dy[s]) * side + dx[s];
        for (int64_t x = 0; x < crop; ++x) dst[y * crop + x] = static_cast<float>(row[x]);
      }
    }
  }
}

Curl::Curl(int64_t action_dim, const CurlConfig& c, Rng& init) : config_(c), action_dim_(action_dim) {
  if (action_dim < 1 || c.frames < 1 || c.crop_size < 8 || c.crop_size > c.image_size || c.feature_dim < 1 || c.hidden < 1)
    fail(DN_EINVAL, "CURL: bad sizes (image " + std::to_string(c.image_size) + ", crop " + std::to_string(c.crop_size) + ")");
  if (c.actor_update_interval < 1 || c.target_update_interval < 1) fail(DN_EINVAL, "CURL: update intervals must be >= 1");
  target_entropy_ = -static_cast<double>(action_dim);
  const int64_t channels = 3 * c.frames, side = PixelConvTrunk::output_side(c.crop_size, c.conv_layers);
  if (side < 1) fail(DN_EINVAL, "CURL: crop_size " + std::to_string(c.crop_size) + " is too small for the conv layers");
  const int64_t flat = c.conv_filters * side * side;
  // Draw order: the critic encoder, the actor's head, the actor, Q1, Q2, W.
  conv_ = std::make_unique<PixelConvTrunk>(channels, c.conv_filters, c.conv_layers, init);
  critic_head_ = std::make_unique<PixelFeatureHead>(flat, c.feature_dim, init);
  actor_head_ = std::make_unique<PixelFeatureHead>(flat, c.feature_dim, init);
  const SacConfig heads = head_config(c);
  actor_ = std::make_unique<SacPolicyHead>(c.feature_dim, action_dim, heads, init);
  const std::vector<int64_t> hidden{c.hidden, c.hidden};
  q1_ = make_mlp(c.feature_dim + action_dim, hidden, 1, heads, init);
  q2_ = make_mlp(c.feature_dim + action_dim, hidden, 1, heads, init);
  w_ = std::make_unique<nn::Parameter>();
  w_->name = "value";
  w_->value = nn::Tensor(nn::Shape{c.feature_dim, c.feature_dim});
  w_->grad = nn::Tensor(nn::Shape{c.feature_dim, c.feature_dim});
  for (int64_t i = 0; i < w_->value.numel(); ++i) w_->value[i] = static_cast<float>(init.uniform());  // torch.rand
  // The targets start as copies (their own draws are overwritten).
  Rng unused(0);
  conv_target_ = std::make_unique<PixelConvTrunk>(channels, c.conv_filters, c.conv_layers, unused);
  critic_head_target_ = std::make_unique<PixelFeatureHead>(flat, c.feature_dim, unused);
  q1_target_ = make_mlp(c.feature_dim + action_dim, hidden, 1, heads, unused);
  q2_target_ = make_mlp(c.feature_dim + action_dim, hidden, 1, heads, unused);
  copy_values(*conv_, *conv_target_);
  copy_values(*critic_head_, *critic_head_target_);
  copy_values(*q1_, *q1_target_);
  copy_values(*q2_, *q2_target_);
  log_alpha_ = std::make_unique<nn::Parameter>();
  log_alpha_->name = "value";
  log_alpha_->value = nn::Tensor(nn::Shape{}, static_cast<float>(std::log(c.init_alpha)));
  log_alpha_->grad = nn::Tensor(nn::Shape{});

  const auto adam = [&](std::vector<nn::Parameter*> params, double lr, double beta1 = 0.9) {
    return std::make_unique<nn::Adam>(std::move(params), nn::AdamOptions{.lr = lr, .beta1 = beta1, .eps = c.adam_eps});
  };
  const std::vector<nn::Parameter*> encoder = joined({conv_.get(), critic_head_.get()});
  q1_opt_ = adam(q1_->parameters(), c.critic_lr);
  q2_opt_ = adam(q2_->parameters(), c.critic_lr);
  critic_encoder_opt_ = adam(encoder, c.critic_lr);
  actor_opt_ = adam(joined({actor_head_.get(), actor_.get()}), c.actor_lr);
  alpha_opt_ = adam({log_alpha_.get()}, c.alpha_lr, c.alpha_beta1);
  encoder_opt_ = adam(encoder, c.encoder_lr);
  curl_encoder_opt_ = adam(encoder, c.encoder_lr);
  curl_w_opt_ = adam({w_.get()}, c.encoder_lr);
}

Curl::~Curl() = default;

Var Curl::critic_features(Var crops, bool detach_conv) const {
  const Var conv = (*conv_)(crops);
  return (*critic_head_)(detach_conv ? crops.tape->detach(conv) : conv);
}

Var Curl::target_features(Var crops) const { return (*critic_head_target_)((*conv_target_)(crops)); }

Var Curl::actor_features(Var crops) const { return (*actor_head_)(crops.tape->detach((*conv_)(crops))); }

Var Curl::q_value(const nn::MLP& q, Var features, Var action) const {
  return nn::reshape(q(nn::concat({features, action}, 1)), nn::Shape{features.shape()[0]});
}

model::Gaussian Curl::action_distribution(Var observation) const {
  const int64_t N = observation.shape()[0], C = 3 * config_.frames, S = config_.image_size, K = config_.crop_size;
  if (observation.numel() != N * C * S * S)
    fail(DN_EINVAL, "CURL acts on stacks of " + std::to_string(C) + "x" + std::to_string(S) + "x" + std::to_string(S));
  const int off = static_cast<int>((S - K) / 2);
  const Var stacks = nn::reshape(observation, nn::Shape{N, C, S, S});
  const Var crop = nn::slice(nn::slice(stacks, 2, off, K), 3, off, K);
  return actor_->distribution(actor_features(crop));
}

model::Metrics Curl::update(nn::Tape& tape, const PolicyBatch& batch, Rng& rng) {
  if (!batch.pixels || batch.time != 2 || !batch.actions || !batch.rewards)
    fail(DN_EINVAL, "CURL trains on stacked transitions (pixels, time 2, actions, rewards)");
  const CurlConfig& c = config_;
  const int64_t B = batch.batch, A = action_dim_, C = 3 * c.frames, S = c.image_size, K = c.crop_size;
  const size_t stack = static_cast<size_t>(C * S * S), crop = static_cast<size_t>(C * K * K);
  // Three independent crops per sample: anchor (the RL observation), positive, next observation.
  offsets_.resize(static_cast<size_t>(6 * B));
  for (int& o : offsets_) o = static_cast<int>(rng.below(static_cast<uint64_t>(S - K)));
  crops_.resize(3 * B * crop);
  const uint8_t* obs = batch.pixels;
  const uint8_t* next = batch.pixels + B * stack;
  crop_stacks(obs, B, C, S, K, &offsets_[0], &offsets_[B], crops_.data());
  crop_stacks(obs, B, C, S, K, &offsets_[2 * B], &offsets_[3 * B], crops_.data() + B * crop);
  crop_stacks(next, B, C, S, K, &offsets_[4 * B], &offsets_[5 * B], crops_.data() + 2 * B * crop);
  const auto crops_of = [&](int k) {
    return tape.external(nn::Shape{B, C, K, K}, std::span<const float>(crops_.data() + k * B * crop, B * crop));
  };
  // The intervals' phase: Q1's Adam steps once per update (and a checkpoint restores its count).
  const int64_t k = q1_opt_->steps();
  const bool actor_step = k % c.actor_update_interval == 0;
  const bool target_step = k % c.target_update_interval == 0;
  model::Metrics m;
  const float alpha = static_cast<float>(std::exp(static_cast<double>(log_alpha_->value[0])));

  // 1. Critic.
  tape.clear();
  {
    const Var anchor = crops_of(0), next_obs = crops_of(2);
    const Var action = tape.external(nn::Shape{B, A}, std::span<const float>(batch.actions + B * A, B * A));
    const Var reward = tape.external(nn::Shape{B}, std::span<const float>(batch.rewards + B, B));
    Var target;
    {
      const model::Gaussian pi = actor_->distribution(actor_features(next_obs));
      const Var u = nn::normal_rsample(pi.mean, pi.std, rng);
      const Var log_pi = nn::tanh_normal_log_prob_sum(u, pi.mean, pi.std);
      const Var a = nn::tanh(u);
      const Var f = target_features(next_obs);
      const Var q_next = minimum(q_value(*q1_target_, f, a), q_value(*q2_target_, f, a)) - log_pi * alpha;
      target = tape.detach(reward + q_next * static_cast<float>(c.discount));
    }
    const Var f = critic_features(anchor, false);
    const Var q1 = q_value(*q1_, f, action), q2 = q_value(*q2_, f, action);
    const Var loss = nn::mean(nn::square(q1 - target)) + nn::mean(nn::square(q2 - target));
    for (nn::Adam* o : {q1_opt_.get(), q2_opt_.get(), critic_encoder_opt_.get()}) o->zero_grad();
    tape.backward(loss);
    double sq = 0;
    for (nn::Adam* o : {q1_opt_.get(), q2_opt_.get(), critic_encoder_opt_.get()}) {
      const double n = grad_norm(o->parameters(), gradient_sync_);
      sq += n * n;
    }
    for (nn::Adam* o : {q1_opt_.get(), q2_opt_.get(), critic_encoder_opt_.get()}) o->step();
    m.push_back({"policy/q_loss", loss.item()});
    m.push_back({"policy/q_mean", 0.5 * (mean_of(q1) + mean_of(q2))});
    m.push_back({"policy/target_mean", mean_of(target)});
    m.push_back({"grad_norm/critic", std::sqrt(sq)});
  }

  // 2. Actor and temperature, on the updated encoder (its conv detached for the actor).
  double actor_loss = 0, alpha_loss = 0, log_prob = 0;
  if (actor_step) {
    tape.clear();
    const Var anchor = crops_of(0);
    const model::Gaussian pi = actor_->distribution(actor_features(anchor));
    const Var u = nn::normal_rsample(pi.mean, pi.std, rng);
    const Var log_pi = nn::tanh_normal_log_prob_sum(u, pi.mean, pi.std);
    const Var a = nn::tanh(u);
    const Var f = tape.detach(critic_features(anchor, true));
    Var loss;
    {
      const std::vector<nn::Parameter*> q = joined({q1_.get(), q2_.get()});
      const nn::FreezeGuard freeze(q);
      loss = nn::mean(log_pi * alpha - minimum(q_value(*q1_, f, a), q_value(*q2_, f, a)));
      actor_opt_->zero_grad();
      tape.backward(loss);
    }
    grad_norm(actor_opt_->parameters(), gradient_sync_);
    actor_opt_->step();
    actor_loss = loss.item();
    log_prob = mean_of(log_pi);
    const Var log_alpha = tape.param(*log_alpha_);
    const Var gap = tape.detach(-log_pi - static_cast<float>(target_entropy_));
    const Var a_loss = nn::mean(nn::exp(log_alpha) * gap);
    alpha_opt_->zero_grad();
    tape.backward(a_loss);
    grad_norm(alpha_opt_->parameters(), gradient_sync_);
    alpha_opt_->step();
    alpha_loss = a_loss.item();
  }
  m.push_back({"policy/actor_loss", actor_loss});
  m.push_back({"policy/alpha_loss", alpha_loss});
  m.push_back({"policy/log_prob", log_prob});
  m.push_back({"policy/alpha", alpha});

  // 3. Targets: the Q nets and the target (key) encoder.
  if (target_step) {
    polyak_update(*q1_, *q1_target_, c.tau_q);
    polyak_update(*q2_, *q2_target_, c.tau_q);
    polyak_update(*conv_, *conv_target_, c.tau_encoder);
    polyak_update(*critic_head_, *critic_head_target_, c.tau_encoder);
  }

  // 4. Contrastive: anchors through the critic encoder, positives through the key (target) encoder.
  {
    tape.clear();
    const Var anchors = critic_features(crops_of(0), false);
    const Var keys = tape.detach(target_features(crops_of(1)));
    const Var loss = bilinear_info_nce(anchors, tape.param(*w_), keys);
    encoder_opt_->zero_grad();
    curl_w_opt_->zero_grad();
    tape.backward(loss);
    grad_norm(encoder_opt_->parameters(), gradient_sync_);
    grad_norm(curl_w_opt_->parameters(), gradient_sync_);
    encoder_opt_->step();
    if (c.double_contrastive_step) curl_encoder_opt_->step();  // the same gradients, its own moments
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
  }
  tape.clear();
  return m;
}

std::vector<std::pair<std::string, std::vector<nn::Parameter*>>> Curl::parameter_groups() const {
  return {{"encoder", conv_->parameters()},
          {"critic_head", critic_head_->parameters()},
          {"actor_head", actor_head_->parameters()},
          {"actor", actor_->parameters()},
          {"q1", q1_->parameters()},
          {"q2", q2_->parameters()},
          {"encoder_target", conv_target_->parameters()},
          {"critic_head_target", critic_head_target_->parameters()},
          {"q1_target", q1_target_->parameters()},
          {"q2_target", q2_target_->parameters()},
          {"bilinear", {w_.get()}},
          {"log_alpha", {log_alpha_.get()}}};
}

std::vector<std::pair<std::string, nn::Adam*>> Curl::optimizers() {
  return {{"q1_opt", q1_opt_.get()},
          {"q2_opt", q2_opt_.get()},
          {"critic_encoder_opt", critic_encoder_opt_.get()},
          {"actor_opt", actor_opt_.get()},
          {"alpha_opt", alpha_opt_.get()},
          {"encoder_opt", encoder_opt_.get()},
          {"curl_encoder_opt", curl_encoder_opt_.get()},
          {"curl_w_opt", curl_w_opt_.get()}};
}

}  // namespace dn::agent
