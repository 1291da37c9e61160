#include "agent/sac.h"

#include <cmath>
#include <span>

#include "core/error.h"
#include "nn/distributions.h"
#include "nn/threads.h"

namespace dn::agent {

using nn::Var;

namespace {

std::vector<int64_t> repeat(int64_t width, int64_t layers) {
  return std::vector<int64_t>(static_cast<size_t>(layers), width);
}

}  // namespace

Var minimum(Var a, Var b) { return -nn::maximum(-a, -b); }

double mean_of(Var x) {
  const float* v = x.data();
  const int64_t n = x.numel();
  double s = 0;
  for (int64_t i = 0; i < n; ++i) s += v[i];
  return s / static_cast<double>(n);
}


namespace {
// clip_grad_norm with max_norm 0 would zero the gradients: 0 means "measure only" here.
double clip_or_measure(std::span<nn::Parameter* const> params, double max_norm, nn::GradientSync* sync) {
  return nn::clip_grad_norm(params, max_norm > 0 ? max_norm : std::numeric_limits<double>::infinity(), sync);
}
}  // namespace

std::unique_ptr<nn::MLP> make_mlp(int64_t in, const std::vector<int64_t>& hidden, int64_t out, const SacConfig& c,
                                  Rng& init) {
  if (c.init == SacConfig::Init::torch_default) return std::make_unique<nn::MLP>(in, hidden, out, init, c.activation);
  Rng scratch(0);
  auto net = std::make_unique<nn::MLP>(in, hidden, out, scratch, c.activation);
  for (const auto& layer : net->layers()) {
    orthogonal_fill(layer->weight.value, init);
    if (layer->bias) layer->bias->value.fill(0.0f);
  }
  return net;
}

std::vector<nn::Parameter*> parameters_of(std::initializer_list<const nn::Module*> modules) {
  std::vector<nn::Parameter*> out;
  for (const nn::Module* m : modules)
    for (nn::Parameter* p : m->parameters()) out.push_back(p);
  return out;
}

std::unique_ptr<nn::Parameter> make_log_alpha(double init_alpha) {
  auto p = std::make_unique<nn::Parameter>();
  p->name = "value";
  p->value = nn::Tensor(nn::Shape{}, static_cast<float>(std::log(init_alpha)));
  p->grad = nn::Tensor(nn::Shape{});
  return p;
}

void copy_values(const nn::Module& from, const nn::Module& to) {
  const auto src = from.parameters(), dst = to.parameters();
  for (size_t k = 0; k < src.size(); ++k) dst[k]->value = src[k]->value;
}

void polyak_update(const nn::Module& online, const nn::Module& target, double tau) {
  const float keep = static_cast<float>(1.0 - tau), mix = static_cast<float>(tau);
  const auto src = online.parameters(), dst = target.parameters();
  for (size_t k = 0; k < src.size(); ++k) {
    const float* p = src[k]->value.data();
    float* t = dst[k]->value.data();
    const int64_t n = dst[k]->value.numel();
    // fma: the same bits whatever the compiler contracts (tests compare them exactly); each element
    // alone, so threading the long tensors changes no value.
#pragma omp parallel for schedule(static) if (n >= nn::kParallelGrain)
    for (int64_t i = 0; i < n; ++i) t[i] = std::fma(mix, p[i], keep * t[i]);
  }
}

void orthogonal_fill(nn::Tensor& weight, Rng& rng) {
  if (weight.shape().rank() < 2) fail(DN_EINVAL, "orthogonal_fill needs a matrix, got shape " + weight.shape().str());
  const int64_t rows = weight.shape()[0], cols = weight.numel() / rows;
  std::vector<double> g(static_cast<size_t>(rows * cols));
  for (double& v : g) v = rng.normal();
  // Orthonormalise the columns of the tall orientation M [n, m] (n >= m): M = G, or G^T when G is wide.
  // Gram-Schmidt gives R a positive diagonal, which is torch's Q * sign(diag R). The columns are worked on
  // in a column-major copy (each contiguous: a strided walk down a row-major 1024 x 1024 G took minutes),
  // with the same operations in the same order, so the bits are those of working on G in place.
  const bool wide = rows < cols;
  const int64_t n = wide ? cols : rows, m = wide ? rows : cols;
  std::vector<double> q(static_cast<size_t>(n * m));  // column j of M at q[j * n, (j + 1) * n)
  const auto g_at = [&](int64_t i, int64_t j) -> double& {
    return g[static_cast<size_t>(wide ? j * cols + i : i * cols + j)];
  };
  for (int64_t j = 0; j < m; ++j)
    for (int64_t i = 0; i < n; ++i) q[static_cast<size_t>(j * n + i)] = g_at(i, j);
  for (int64_t j = 0; j < m; ++j) {
    double* cj = q.data() + j * n;
    for (int pass = 0; pass < 2; ++pass)  // twice: modified Gram-Schmidt loses orthogonality on near-dependent columns
      for (int64_t l = 0; l < j; ++l) {
        const double* cl = q.data() + l * n;
        double dot = 0;
        for (int64_t i = 0; i < n; ++i) dot += cl[i] * cj[i];
        for (int64_t i = 0; i < n; ++i) cj[i] -= dot * cl[i];
      }
    double norm = 0;
    for (int64_t i = 0; i < n; ++i) norm += cj[i] * cj[i];
    norm = std::sqrt(norm);
    for (int64_t i = 0; i < n; ++i) cj[i] /= norm;
  }
  // Either way the result's row-major layout is W's.
  for (int64_t j = 0; j < m; ++j)
    for (int64_t i = 0; i < n; ++i) g_at(i, j) = q[static_cast<size_t>(j * n + i)];
  for (int64_t i = 0; i < weight.numel(); ++i) weight[i] = static_cast<float>(g[static_cast<size_t>(i)]);
}

SacTerms& SacTerms::operator+=(const SacTerms& o) {
  q_loss += o.q_loss, actor_loss += o.actor_loss, alpha_loss += o.alpha_loss, alpha += o.alpha;
  q_mean += o.q_mean, target_mean += o.target_mean, log_prob += o.log_prob;
  actor_grad_norm += o.actor_grad_norm, q_grad_norm += o.q_grad_norm;
  return *this;
}

SacPolicyHead::SacPolicyHead(int64_t feature_size, int64_t action_dim, const SacConfig& c, Rng& init)
    : net_(make_mlp(feature_size, repeat(c.actor_hidden, c.actor_layers), 2 * action_dim, c, init)),
      action_dim_(action_dim),
      kind_(c.actor_kind),
      mean_scale_(static_cast<float>(c.mean_scale)),
      raw_init_std_(static_cast<float>(std::log(std::expm1(c.init_std)))),
      min_std_(static_cast<float>(c.min_std)),
      log_std_min_(static_cast<float>(c.log_std_min)),
      log_std_max_(static_cast<float>(c.log_std_max)) {
  register_module("net", *net_);
}

model::Gaussian SacPolicyHead::distribution(Var features) const {
  const auto halves = nn::chunk((*net_)(features), 2, 1);
  if (kind_ == SacConfig::ActorKind::tanh_normal_scaled) {
    // The world model's Actor, op for op (so the same weights give the same bits).
    const Var mean = nn::tanh(halves[0] * (1.0f / mean_scale_)) * mean_scale_;
    const Var std = nn::softplus(halves[1] + raw_init_std_) + min_std_;
    return {mean, std};
  }
  // pytorch_sac's DiagGaussianActor: the raw log std squashed into [log_std_min, log_std_max].
  const Var log_std = (nn::tanh(halves[1]) + 1.0f) * (0.5f * (log_std_max_ - log_std_min_)) + log_std_min_;
  return {halves[0], nn::exp(log_std)};
}

Sac::Sac(int64_t feature_size, int64_t action_dim, const SacConfig& c, Rng& init)
    : config_(c), feature_size_(feature_size), action_dim_(action_dim) {
  if (feature_size <= 0 || action_dim <= 0)
    fail(DN_EINVAL, "SAC needs positive feature and action sizes, got " + std::to_string(feature_size) + " and " +
                        std::to_string(action_dim));
  if (c.hidden <= 0 || c.q_layers < 0 || c.actor_hidden <= 0 || c.actor_layers < 0)
    fail(DN_EINVAL, "SAC network sizes must be positive");
  if (c.target_update_interval < 1 || c.actor_update_interval < 1)
    fail(DN_EINVAL, "SAC update intervals must be at least 1");
  if (!(c.init_alpha > 0)) fail(DN_EINVAL, "SAC init_alpha must be positive");
  if (!(c.tau >= 0 && c.tau <= 1)) fail(DN_EINVAL, "SAC tau must be in [0, 1]");
  target_entropy_ = std::isnan(c.target_entropy) ? -static_cast<double>(action_dim) : c.target_entropy;

  actor_ = std::make_unique<SacPolicyHead>(feature_size, action_dim, c, init);
  const auto q_net = [&](Rng& rng) { return make_mlp(feature_size + action_dim, repeat(c.hidden, c.q_layers), 1, c, rng); };
  q1_ = q_net(init);
  q2_ = q_net(init);
  Rng unused(0);  // overwritten by the copies below
  q1_target_ = q_net(unused);
  q2_target_ = q_net(unused);
  copy_values(*q1_, *q1_target_);
  copy_values(*q2_, *q2_target_);

  log_alpha_ = make_log_alpha(c.init_alpha);

  actor_opt_ = std::make_unique<nn::Adam>(actor_->parameters(), nn::AdamOptions{.lr = c.actor_lr, .eps = c.adam_eps});
  q_params_ = q1_->parameters();
  for (nn::Parameter* p : q2_->parameters()) q_params_.push_back(p);
  // One Adam per Q net (the nets' parameter names coincide, and a checkpoint names moments by them);
  // the reference's one Adam over both is the same update, as Adam acts on each element alone and the
  // clipping below takes the norm over both nets.
  q1_opt_ = std::make_unique<nn::Adam>(q1_->parameters(), nn::AdamOptions{.lr = c.q_lr, .eps = c.adam_eps});
  q2_opt_ = std::make_unique<nn::Adam>(q2_->parameters(), nn::AdamOptions{.lr = c.q_lr, .eps = c.adam_eps});
  alpha_opt_ = std::make_unique<nn::Adam>(std::vector<nn::Parameter*>{log_alpha_.get()},
                                          nn::AdamOptions{.lr = c.alpha_lr, .eps = c.adam_eps});
}

Sac::~Sac() = default;

double Sac::alpha() const { return std::exp(static_cast<double>(log_alpha_->value[0])); }

std::vector<std::pair<std::string, std::vector<nn::Parameter*>>> Sac::parameter_groups() const {
  return {{"actor", actor_->parameters()},         {"q1", q1_->parameters()},
          {"q2", q2_->parameters()},               {"q1_target", q1_target_->parameters()},
          {"q2_target", q2_target_->parameters()}, {"log_alpha", {log_alpha_.get()}}};
}

std::vector<std::pair<std::string, nn::Adam*>> Sac::optimizers() {
  return {{"actor_opt", actor_opt_.get()}, {"q1_opt", q1_opt_.get()}, {"q2_opt", q2_opt_.get()}, {"alpha_opt", alpha_opt_.get()}};
}

Var Sac::q_value(const nn::MLP& q, Var obs, Var action) const {
  return nn::reshape(q(nn::concat({obs, action}, 1)), nn::Shape{obs.shape()[0]});
}

void Sac::polyak(const nn::MLP& online, const nn::MLP& target) const {
  polyak_update(online, target, config_.tau);
}

SacTerms Sac::update(nn::Tape& tape, const Transitions& batch, Rng& rng) {
  const int64_t N = batch.count, F = feature_size_, A = action_dim_;
  if (N <= 0 || !batch.obs || !batch.action || !batch.reward || !batch.next_obs)
    fail(DN_EINVAL, "SAC update needs count > 0 and obs, action, reward and next_obs");
  const SacConfig& c = config_;
  const bool actor_step = steps_ % c.actor_update_interval == 0;
  const bool target_step = steps_ % c.target_update_interval == 0;

  tape.clear();
  const auto rows = [N](const float* p, int64_t width) { return std::span<const float>(p, static_cast<size_t>(N * width)); };
  const Var obs = tape.external(nn::Shape{N, F}, rows(batch.obs, F));
  const Var next_obs = tape.external(nn::Shape{N, F}, rows(batch.next_obs, F));
  const Var action = tape.external(nn::Shape{N, A}, rows(batch.action, A));
  const Var reward = tape.external(nn::Shape{N}, rows(batch.reward, 1));

  SacTerms terms;
  // 1. The on-policy sample at s, shared by the actor and alpha losses; alpha read once, as a constant.
  const float alpha = static_cast<float>(std::exp(static_cast<double>(log_alpha_->value[0])));
  terms.alpha = alpha;
  const model::Gaussian pi = actor_->distribution(obs);
  const Var u = nn::normal_rsample(pi.mean, pi.std, rng);
  const Var log_pi = nn::tanh_normal_log_prob_sum(u, pi.mean, pi.std);  // [N]
  const Var a_pi = nn::tanh(u);
  terms.log_prob = mean_of(log_pi);

  // 2. The soft target, cut from the graph.
  Var target;
  {
    const model::Gaussian next = actor_->distribution(next_obs);
    const Var u_next = nn::normal_rsample(next.mean, next.std, rng);
    const Var log_p_next = nn::tanh_normal_log_prob_sum(c.official_target_logprob ? u : u_next, next.mean, next.std);
    const Var a_next = nn::tanh(u_next);
    const Var q_next = minimum(q_value(*q1_target_, next_obs, a_next), q_value(*q2_target_, next_obs, a_next));
    const Var soft_q = q_next - log_p_next * alpha;
    Var bootstrap = soft_q * static_cast<float>(c.discount);
    if (batch.nonterminal) bootstrap = bootstrap * tape.external(nn::Shape{N}, rows(batch.nonterminal, 1));
    target = tape.detach(reward + bootstrap);
  }
  terms.target_mean = mean_of(target);

  // 3. Q step. The two nets share no parameters, so one backward of the sum equals the reference's two.
  {
    const Var q1 = q_value(*q1_, obs, action), q2 = q_value(*q2_, obs, action);
    const Var mse1 = nn::mean(nn::square(q1 - target)), mse2 = nn::mean(nn::square(q2 - target));
    const Var q_loss = c.q_loss_half ? mse1 * 0.5f + mse2 * 0.5f : mse1 + mse2;
    terms.q_mean = 0.5 * (mean_of(q1) + mean_of(q2));
    q1_opt_->zero_grad();
    q2_opt_->zero_grad();
    tape.backward(q_loss);
    terms.q_grad_norm = clip_or_measure(q_params_, c.q_grad_clip, gradient_sync_);
    q1_opt_->step();
    q2_opt_->step();
    terms.q_loss = q_loss.item();
  }

  if (actor_step) {
    // 4. Actor step through the updated Q nets (their leaves read the parameters' storage, now stepped);
    // frozen, so the gradient passes through them into a~ only.
    {
      nn::FreezeGuard freeze(q_params_);
      const Var q_pi = minimum(q_value(*q1_, obs, a_pi), q_value(*q2_, obs, a_pi));
      const Var actor_loss = nn::mean(log_pi * alpha - q_pi);
      actor_opt_->zero_grad();
      tape.backward(actor_loss);
      terms.actor_grad_norm = clip_or_measure(actor_opt_->parameters(), c.actor_grad_clip, gradient_sync_);
      actor_opt_->step();
      terms.actor_loss = actor_loss.item();
    }
    // 5. Temperature step on the same log pi(a~|s), detached.
    const Var log_alpha = tape.param(*log_alpha_);
    const Var entropy_gap = tape.detach(log_pi) + static_cast<float>(target_entropy_);  // log pi + H: > 0 when too certain
    const Var alpha_loss = c.alpha_loss_uses_log_alpha ? -nn::mean(log_alpha * entropy_gap)
                                                      : nn::mean(nn::exp(log_alpha) * -entropy_gap);
    alpha_opt_->zero_grad();
    tape.backward(alpha_loss);
    clip_or_measure(alpha_opt_->parameters(), c.alpha_grad_clip, gradient_sync_);
    alpha_opt_->step();
    terms.alpha_loss = alpha_loss.item();
  }

  // 6. Targets.
  if (target_step) {
    polyak(*q1_, *q1_target_);
    polyak(*q2_, *q2_target_);
  }
  ++steps_;
  tape.clear();  // drop the nodes that point into the caller's batch
  return terms;
}

}  // namespace dn::agent
