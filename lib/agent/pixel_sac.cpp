#include "agent/pixel_sac.h"

#include <cmath>
#include <limits>

#include "core/error.h"
#include "nn/distributions.h"

namespace dn::agent {

using nn::Var;

namespace {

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

SacConfig head_config(const PixelSacConfig& c) {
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
  // x / 255 inside the first conv's im2col: the scaled stacks are never stored
  Var x = pixels;
  for (size_t l = 0; l < convs_.size(); ++l) x = (*convs_[l])(x, nn::Activation::relu, l == 0 ? 1.0f / 255.0f : 1.0f);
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

PixelSac::PixelSac(int64_t action_dim, const PixelSacConfig& c, Rng& init) : config_(c), action_dim_(action_dim) {
  if (action_dim < 1 || c.frames < 1 || c.crop_size < 8 || c.crop_size > c.image_size || c.feature_dim < 1 || c.hidden < 1)
    fail(DN_EINVAL, "pixel SAC: bad sizes (image " + std::to_string(c.image_size) + ", crop " + std::to_string(c.crop_size) + ")");
  if (c.actor_update_interval < 1 || c.target_update_interval < 1) fail(DN_EINVAL, "pixel SAC: update intervals must be >= 1");
  target_entropy_ = -static_cast<double>(action_dim);
  const int64_t channels = 3 * c.frames, side = PixelConvTrunk::output_side(c.crop_size, c.conv_layers);
  if (side < 1) fail(DN_EINVAL, "pixel SAC: crop_size " + std::to_string(c.crop_size) + " is too small for the conv layers");
  const int64_t flat = c.conv_filters * side * side;
  conv_ = std::make_unique<PixelConvTrunk>(channels, c.conv_filters, c.conv_layers, init);
  critic_head_ = std::make_unique<PixelFeatureHead>(flat, c.feature_dim, init);
  actor_head_ = std::make_unique<PixelFeatureHead>(flat, c.feature_dim, init);
  const SacConfig heads = head_config(c);
  actor_ = std::make_unique<SacPolicyHead>(c.feature_dim, action_dim, heads, init);
  const std::vector<int64_t> hidden{c.hidden, c.hidden};
  q1_ = make_mlp(c.feature_dim + action_dim, hidden, 1, heads, init);
  q2_ = make_mlp(c.feature_dim + action_dim, hidden, 1, heads, init);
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
  log_alpha_ = make_log_alpha(c.init_alpha);
  q1_opt_ = adam(q1_->parameters(), c.critic_lr);
  q2_opt_ = adam(q2_->parameters(), c.critic_lr);
  critic_encoder_opt_ = adam(encoder_parameters(), c.critic_lr);
  actor_opt_ = adam(parameters_of({actor_head_.get(), actor_.get()}), c.actor_lr);
  alpha_opt_ = adam({log_alpha_.get()}, c.alpha_lr, c.alpha_beta1);
}

PixelSac::~PixelSac() = default;

std::unique_ptr<nn::Adam> PixelSac::adam(std::vector<nn::Parameter*> params, double lr, double beta1, double weight_decay) const {
  return std::make_unique<nn::Adam>(std::move(params),
                                    nn::AdamOptions{.lr = lr, .beta1 = beta1, .eps = config_.adam_eps, .weight_decay = weight_decay});
}

std::vector<nn::Parameter*> PixelSac::encoder_parameters() const { return parameters_of({conv_.get(), critic_head_.get()}); }

float PixelSac::alpha() const { return static_cast<float>(std::exp(static_cast<double>(log_alpha_->value[0]))); }

Var PixelSac::critic_features(Var crops, bool detach_conv) const {
  const Var conv = (*conv_)(crops);
  return (*critic_head_)(detach_conv ? crops.tape->detach(conv) : conv);
}

Var PixelSac::target_features(Var crops) const { return (*critic_head_target_)((*conv_target_)(crops)); }

Var PixelSac::actor_features(Var crops) const { return (*actor_head_)(crops.tape->detach((*conv_)(crops))); }

namespace {
Var q_value(const nn::MLP& q, Var features, Var action) {
  return nn::reshape(q(nn::concat({features, action}, 1)), nn::Shape{features.shape()[0]});
}
}  // namespace

Var PixelSac::centre_crops(Var observation) const {
  const int64_t N = observation.shape()[0], C = 3 * config_.frames, S = config_.image_size, K = config_.crop_size;
  if (observation.numel() != N * C * S * S)
    fail(DN_EINVAL, std::string(kind()) + " acts on stacks of " + std::to_string(C) + "x" + std::to_string(S) + "x" + std::to_string(S));
  const int off = static_cast<int>((S - K) / 2);
  Var stacks = nn::reshape(observation, nn::Shape{N, C, S, S});
  if (K < S) stacks = nn::slice(nn::slice(stacks, 2, off, K), 3, off, K);
  return stacks;
}

model::Gaussian PixelSac::action_distribution(Var observation) const {
  return actor_->distribution(actor_features(centre_crops(observation)));
}

Var PixelSac::observation_features(Var observation) const { return critic_features(centre_crops(observation), false); }

std::vector<nn::Parameter*> PixelSac::observation_feature_parameters() const {
  std::vector<nn::Parameter*> p = conv_->parameters();
  for (nn::Parameter* q : critic_head_->parameters()) p.push_back(q);
  return p;
}

void PixelSac::check_batch(const PolicyBatch& batch, const char* method) const {
  if (!batch.pixels || batch.time != 2 || !batch.actions || !batch.rewards || batch.batch < 1)
    fail(DN_EINVAL, std::string(method) + " trains on stacked transitions (pixels, time 2, actions, rewards)");
}

void PixelSac::crop_batch(const PolicyBatch& batch, int count, Rng& rng) {
  const int64_t B = batch.batch, C = 3 * config_.frames, S = config_.image_size, K = config_.crop_size;
  const size_t stack = static_cast<size_t>(C * S * S), crop = static_cast<size_t>(C * K * K);
  offsets_.resize(static_cast<size_t>(2 * (count + 1) * B));
  // [0, S - crop): the official np.random.randint bound, so offset S - crop itself is never drawn.
  for (int& o : offsets_) o = static_cast<int>(rng.below(static_cast<uint64_t>(S - K)));
  crops_.resize((count + 1) * B * crop);
  for (int k = 0; k <= count; ++k) {
    const uint8_t* rows = batch.pixels + (k == count ? B * stack : 0);  // row 1 (o') for the last
    crop_stacks(rows, B, C, S, K, &offsets_[(2 * k) * B], &offsets_[(2 * k + 1) * B], crops_.data() + k * B * crop);
  }
  crop_batch_ = B;
}

Var PixelSac::crops(nn::Tape& tape, int k) const {
  const int64_t B = crop_batch_, C = 3 * config_.frames, K = config_.crop_size;
  const size_t crop = static_cast<size_t>(C * K * K);
  return tape.external(nn::Shape{B, C, K, K}, std::span<const float>(crops_.data() + k * B * crop, B * crop));
}

void PixelSac::critic_step(nn::Tape& tape, Var obs, Var next_obs, const PolicyBatch& batch, float alpha, Rng& rng,
                           model::Metrics& m) {
  const int64_t B = batch.batch, A = action_dim_;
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
    target = tape.detach(reward + q_next * static_cast<float>(config_.discount));
  }
  const Var f = critic_features(obs, false);
  const Var q1 = q_value(*q1_, f, action), q2 = q_value(*q2_, f, action);
  const Var loss = nn::mean(nn::square(q1 - target)) + nn::mean(nn::square(q2 - target));
  const std::array<nn::Adam*, 3> opts{q1_opt_.get(), q2_opt_.get(), critic_encoder_opt_.get()};
  for (nn::Adam* o : opts) o->zero_grad();
  tape.backward(loss);
  double sq = 0;
  for (nn::Adam* o : opts) {
    // The official codes clip nothing: averaged over processes (MPI) and measured.
    const double n = nn::clip_grad_norm(o->parameters(), std::numeric_limits<double>::infinity(), gradient_sync_);
    sq += n * n;
  }
  for (nn::Adam* o : opts) o->step();
  m.push_back({"policy/q_loss", loss.item()});
  m.push_back({"policy/q_mean", 0.5 * (mean_of(q1) + mean_of(q2))});
  m.push_back({"policy/target_mean", mean_of(target)});
  m.push_back({"grad_norm/critic", std::sqrt(sq)});
}

void PixelSac::actor_step(bool due, nn::Tape& tape, Var obs, float alpha, Rng& rng, model::Metrics& m,
                          Var* critic_features) {
  if (!due) {
    for (const char* name : {"policy/actor_loss", "policy/alpha_loss", "policy/log_prob", "grad_norm/actor"}) m.push_back({name, 0.0});
    return;
  }
  // One forward of the (just-updated) conv serves both heads: the actor's and, detached, the critic's
  // (and the caller's later loss through critic_features).
  const Var conv_live = (*conv_)(obs);
  const Var conv = tape.detach(conv_live);
  const model::Gaussian pi = actor_->distribution((*actor_head_)(conv));
  const Var u = nn::normal_rsample(pi.mean, pi.std, rng);
  const Var log_pi = nn::tanh_normal_log_prob_sum(u, pi.mean, pi.std);
  const Var a = nn::tanh(u);
  Var f;
  if (critic_features) {
    *critic_features = (*critic_head_)(conv_live);
    f = tape.detach(*critic_features);
  } else {
    f = tape.detach((*critic_head_)(conv));
  }
  Var loss;
  {
    const std::vector<nn::Parameter*> q = parameters_of({q1_.get(), q2_.get()});
    const nn::FreezeGuard freeze(q);
    loss = nn::mean(log_pi * alpha - minimum(q_value(*q1_, f, a), q_value(*q2_, f, a)));
    actor_opt_->zero_grad();
    tape.backward(loss);
  }
  const double norm = nn::clip_grad_norm(actor_opt_->parameters(), std::numeric_limits<double>::infinity(), gradient_sync_);
  actor_opt_->step();
  const Var log_alpha = tape.param(*log_alpha_);
  const Var gap = tape.detach(-log_pi - static_cast<float>(target_entropy_));
  const Var alpha_loss = nn::mean(nn::exp(log_alpha) * gap);
  alpha_opt_->zero_grad();
  tape.backward(alpha_loss);
  nn::clip_grad_norm(alpha_opt_->parameters(), std::numeric_limits<double>::infinity(), gradient_sync_);
  alpha_opt_->step();
  m.push_back({"policy/actor_loss", loss.item()});
  m.push_back({"policy/alpha_loss", alpha_loss.item()});
  m.push_back({"policy/log_prob", mean_of(log_pi)});
  m.push_back({"grad_norm/actor", norm});
}

void PixelSac::update_targets() {
  polyak_update(*q1_, *q1_target_, config_.tau_q);
  polyak_update(*q2_, *q2_target_, config_.tau_q);
  polyak_update(*conv_, *conv_target_, config_.tau_encoder);
  polyak_update(*critic_head_, *critic_head_target_, config_.tau_encoder);
}

std::vector<std::pair<std::string, std::vector<nn::Parameter*>>> PixelSac::parameter_groups() const {
  std::vector<std::pair<std::string, std::vector<nn::Parameter*>>> g{
      {"encoder", conv_->parameters()},
      {"critic_head", critic_head_->parameters()},
      {"actor_head", actor_head_->parameters()},
      {"actor", actor_->parameters()},
      {"q1", q1_->parameters()},
      {"q2", q2_->parameters()},
      {"encoder_target", conv_target_->parameters()},
      {"critic_head_target", critic_head_target_->parameters()},
      {"q1_target", q1_target_->parameters()},
      {"q2_target", q2_target_->parameters()},
      {"log_alpha", {log_alpha_.get()}}};
  for (auto& extra : extra_groups()) g.push_back(std::move(extra));
  return g;
}

std::vector<std::pair<std::string, nn::Adam*>> PixelSac::optimizers() {
  std::vector<std::pair<std::string, nn::Adam*>> o{{"q1_opt", q1_opt_.get()},
                                                   {"q2_opt", q2_opt_.get()},
                                                   {"critic_encoder_opt", critic_encoder_opt_.get()},
                                                   {"actor_opt", actor_opt_.get()},
                                                   {"alpha_opt", alpha_opt_.get()}};
  for (auto& extra : extra_optimizers()) o.push_back(extra);
  return o;
}

}  // namespace dn::agent
