#include "model/tia_family.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <span>
#include <utility>

#include "core/error.h"
#include "nn/distributions.h"

namespace dn::model {

using nn::Var;

namespace {

struct TiaFilterState final : FilterState {
  FilterScope scope = FilterScope::all;
  std::vector<float> h_task, s_task, h_dist, s_dist;  // the last posterior of each branch
  // The distractor branch's posterior noise: a stream forked from the caller's at the episode's first
  // step, so that filtering it or not leaves the caller's stream (and the actions) unchanged.
  Rng distractor_rng;
  bool started = false;
};

std::vector<nn::Parameter*> params_of(std::initializer_list<const nn::Module*> modules) {
  std::vector<nn::Parameter*> out;
  for (const nn::Module* m : modules)
    for (nn::Parameter* p : m->parameters()) out.push_back(p);
  return out;
}

// The same values, half of the gradient: the decoders' input in L_dec = L_task + L_dis, where
// -LL_joint appears twice and each branch must get it once (tia.md §5.4). x * 0.5 + x * 0.5 is x exactly.
Var half_gradient(nn::Tape& tape, Var x) { return x * 0.5f + tape.detach(x) * 0.5f; }

// -log N(target; mean, 1) summed over each row's elements, averaged over rows, with its constant.
struct Nll {
  Var value, squared_sum;
};
Nll unit_gaussian_nll(Var mean, Var target, int64_t rows, int64_t elements) {
  const Var sq = nn::squared_distance(mean, target);
  const double log_2pi = std::log(2.0 * std::numbers::pi);
  return {sq * static_cast<float>(0.5 / static_cast<double>(rows)) + static_cast<float>(0.5 * elements * log_2pi), sq};
}

Var row(nn::Tape& tape, const std::vector<float>& v) { return tape.constant(nn::Shape{1, static_cast<int64_t>(v.size())}, v); }

float* append(float* out, Var h, Var s) {
  out = std::copy_n(h.data(), h.numel(), out);
  return std::copy_n(s.data(), s.numel(), out);
}

}  // namespace

TiaFamily::TiaFamily(const FamilyConfig& c, Rng& init)
    : net_(c.network, init),
      weights_(c.tia),
      grad_clip_(c.grad_clip),
      task_params_(params_of({&net_.task_encoder, &net_.task_transition, &net_.task_reward})),
      distractor_params_(params_of({&net_.distractor_encoder, &net_.distractor_transition, &net_.distractor_only_decoder})),
      decode_params_(params_of({&net_.task_decoder, &net_.distractor_decoder, &net_.mask})),
      adversary_params_(params_of({&net_.adversarial_reward})),
      task_opt_(task_params_, nn::AdamOptions{.lr = c.lr, .eps = c.adam_eps}),
      distractor_opt_(distractor_params_, nn::AdamOptions{.lr = c.lr, .eps = c.adam_eps}),
      decode_opt_(decode_params_, nn::AdamOptions{.lr = c.lr, .eps = c.adam_eps}),
      adversary_opt_(adversary_params_, nn::AdamOptions{.lr = c.tia.reward_lr, .eps = c.adam_eps}) {
  if (c.tia.reward_opt_iters < 0) fail(DN_EINVAL, "tia: reward_opt_iters must be >= 0");
  groups_.push_back({"task", c.network.sizes.x_feature()});
  groups_.push_back({"distractor", c.network.sizes.y_feature()});
}

std::vector<std::pair<std::string, nn::Adam*>> TiaFamily::optimizers() {
  return {{"task_adam", &task_opt_}, {"distractor_adam", &distractor_opt_}, {"decode_adam", &decode_opt_},
          {"adversary_adam", &adversary_opt_}};
}

ModelStep TiaFamily::step(nn::Tape& tape, const SequenceBatch& batch, Rng& rng, bool update) {
  const WorldModelConfig& c = net_.config();
  const int64_t T = batch.time, B = batch.batch, N = T * B, S = c.image_size, A = c.action_dim;
  if (static_cast<int64_t>(batch.images.size()) != N * 3 * S * S || static_cast<int64_t>(batch.actions.size()) != N * A ||
      static_cast<int64_t>(batch.rewards.size()) != N)
    fail(DN_EINVAL, "tia: batch arrays do not match time x batch");
  tape.clear();

  // Both branches filter the batch from zero states with the same actions (tia.md §1).
  const Var images = tape.external(nn::Shape{N, 3, S, S}, batch.images);
  const Var actions = tape.constant(nn::Shape{T, B, A}, batch.actions);
  const Var rewards = tape.constant(nn::Shape{N, 1}, batch.rewards);
  const Var task_embed = nn::reshape(net_.task_encoder(images), nn::Shape{T, B, c.embedding_size});
  const Var dist_embed = nn::reshape(net_.distractor_encoder(images), nn::Shape{T, B, c.embedding_size});
  LatentState task = net_.task_transition.initial_state(tape, B), dist = net_.distractor_transition.initial_state(tape, B);
  std::vector<Var> kl_task, kl_dist, f_task, f_dist;
  for (int64_t t = 0; t < T; ++t) {
    const Var a = nn::select(actions, 0, t);
    StepDistributions dt, dd;
    task = net_.task_transition.observe_step(task, a, nn::select(task_embed, 0, t), rng, dt);
    dist = net_.distractor_transition.observe_step(dist, a, nn::select(dist_embed, 0, t), rng, dd);
    kl_task.push_back(nn::normal_kl_sum(dt.post_x.mean, dt.post_x.std, dt.prior_x.mean, dt.prior_x.std));
    kl_dist.push_back(nn::normal_kl_sum(dd.post_x.mean, dd.post_x.std, dd.prior_x.mean, dd.prior_x.std));
    f_task.push_back(x_feature(task));
    f_dist.push_back(x_feature(dist));
  }
  const Var ft = nn::concat(f_task, 0), fd = nn::concat(f_dist, 0);  // [N, F], time-major

  // The adversarial head first: reward_opt_iters Adam steps on the stop-gradient distractor features of
  // this batch (tia.md §5.3), on a tape of its own.
  if (update)
    for (int i = 0; i < weights_.reward_opt_iters; ++i) {
      adversary_tape_.clear();
      adversary_opt_.zero_grad();
      const Var in = adversary_tape_.constant(nn::Shape{N, fd.shape()[1]}, std::span<const float>(fd.data(), fd.numel()));
      const Var target = adversary_tape_.constant(nn::Shape{N, 1}, batch.rewards);
      adversary_tape_.backward(unit_gaussian_nll(net_.adversarial_reward(in), target, N, 1).value);
      nn::clip_grad_norm(adversary_params_, grad_clip_, gradient_sync_);
      adversary_opt_.step();
    }

  const TiaImages img = net_.compose(half_gradient(tape, ft), half_gradient(tape, fd));
  const Nll joint = unit_gaussian_nll(img.joint, images, N, 3 * S * S);
  const Nll only = unit_gaussian_nll(net_.distractor_only_decoder(fd), images, N, 3 * S * S);
  const Nll task_reward = unit_gaussian_nll(net_.task_reward(ft), rewards, N, 1);
  const Nll adversary = unit_gaussian_nll(net_.adversarial_reward(fd), rewards, N, 1);  // after its steps
  const Var kl_t = nn::mean(nn::stack(kl_task, 0)), kl_d = nn::mean(nn::stack(kl_dist, 0));
  const auto clamped = [](Var kl, double free_nats) { return free_nats > 0 ? nn::clamp_min(kl, static_cast<float>(free_nats)) : kl; };

  // L_task = KL+ - LL_joint - LL_r+;  L_dis = KL- + lambda_Radv LL_r- - LL_joint - lambda_Os LL_only.
  const Var task_reward_term = c.reward_scale == 1.0f ? task_reward.value : task_reward.value * c.reward_scale;
  const Var loss_task = clamped(kl_t, weights_.free_nats) * static_cast<float>(weights_.kl_scale) + joint.value + task_reward_term;
  const Var loss_dist = clamped(kl_d, weights_.free_nats) * static_cast<float>(weights_.distractor_kl_scale) -
                        adversary.value * static_cast<float>(weights_.adversarial_scale) + joint.value +
                        only.value * static_cast<float>(weights_.distractor_recon_scale);
  const Var loss = loss_task + loss_dist;

  ModelStep out;
  if (update) {
    task_opt_.zero_grad();
    distractor_opt_.zero_grad();
    decode_opt_.zero_grad();
    {
      const nn::FreezeGuard adversary_frozen(adversary_params_);  // moved only by its own steps above
      tape.backward(loss);
    }
    double sq = 0;
    for (auto* group : {&task_params_, &distractor_params_, &decode_params_}) {
      const double norm = nn::clip_grad_norm(*group, grad_clip_, gradient_sync_);
      sq += norm * norm;
    }
    out.grad_norm = std::sqrt(sq);
    task_opt_.step();
    distractor_opt_.step();
    decode_opt_.step();
  }
  const double pixels = 3.0 * S * S;
  double mask_sum = 0;
  for (int64_t i = 0; i < img.mask.numel(); ++i) mask_sum += img.mask.data()[i];
  const double task_reward_mse = task_reward.squared_sum.item() / static_cast<double>(N);
  out.terms = {{"loss/total", loss.item()},
               {"loss/task", loss_task.item()},
               {"loss/distractor", loss_dist.item()},
               {"loss/obs", joint.value.item()},
               {"loss/obs_only", only.value.item()},
               {"loss/reward", task_reward.value.item()},
               {"loss/reward_adversary", adversary.value.item()},
               {"loss/kl_x", kl_t.item()},
               {"loss/kl_y", kl_d.item()},
               {"mse/obs", joint.squared_sum.item() / (static_cast<double>(N) * pixels)},
               {"mse/reward", task_reward_mse},
               {"mse/reward_x", task_reward_mse},
               {"mse/reward_adversary", adversary.squared_sum.item() / static_cast<double>(N)},
               {"mask/mean", mask_sum / static_cast<double>(img.mask.numel())}};
  out.signal.assign(ft.data(), ft.data() + ft.numel());
  return out;
}

Var TiaFamily::imagine_step(Var signal, Var action, Rng& rng) const {
  const LatentSizes s = net_.task_sizes();
  const int64_t parts[2] = {s.x_belief, s.x_state};
  auto hs = nn::split(signal, 1, parts);
  net_.task_transition.imagine_step(hs[0], hs[1], action, rng);
  return nn::concat({hs[0], hs[1]}, 1);
}

std::vector<nn::Parameter*> TiaFamily::imagination_parameters() const {
  std::vector<nn::Parameter*> params = net_.task_transition.x_prior_parameters();
  for (nn::Parameter* p : net_.task_reward.parameters()) params.push_back(p);
  return params;
}

std::unique_ptr<FilterState> TiaFamily::start_episode(FilterScope scope) const {
  const LatentSizes t = net_.task_sizes(), d = net_.distractor_sizes();
  auto state = std::make_unique<TiaFilterState>();
  state->scope = scope;
  state->h_task.assign(static_cast<size_t>(t.x_belief), 0.0f);
  state->s_task.assign(static_cast<size_t>(t.x_state), 0.0f);
  state->h_dist.assign(static_cast<size_t>(d.x_belief), 0.0f);
  state->s_dist.assign(static_cast<size_t>(d.x_state), 0.0f);
  return state;
}

void TiaFamily::filter(FilterState& base, const uint8_t* frames, const float* actions, int64_t steps, bool posterior_mean,
                       nn::Tape& tape, Rng& rng, float* features) const {
  auto* state = dynamic_cast<TiaFilterState*>(&base);
  if (!state) fail(DN_EINVAL, "filter: the state was made by another world-model family");
  if (steps < 1) return;
  const WorldModelConfig& c = net_.config();
  const int64_t S = c.image_size, A = c.action_dim, F = feature_size(), Ft = signal_size();
  const bool both = state->scope == FilterScope::all;
  if (!state->started) {
    Rng fork = rng;
    state->distractor_rng.reseed(derive_seed(fork.next_u64(), 0x7d1a));
    state->started = true;
  }
  tape.clear();
  std::vector<float> images(static_cast<size_t>(steps * 3 * S * S));
  frames_to_model_input(frames, steps, static_cast<int>(S), images.data());
  const Var in = tape.constant(nn::Shape{steps, 3, S, S}, images);
  const Var task_embed = net_.task_encoder(in);
  const Var dist_embed = both ? net_.distractor_encoder(in) : Var{};
  LatentState task, dist;
  task.hx = row(tape, state->h_task), task.sx = row(tape, state->s_task);
  dist.hx = row(tape, state->h_dist), dist.sx = row(tape, state->s_dist);
  const Var action_rows = tape.constant(nn::Shape{steps, A}, std::vector<float>(actions, actions + steps * A));
  for (int64_t t = 0; t < steps; ++t) {
    const Var a = nn::slice(action_rows, 0, t, 1);
    float* out = features + t * F;
    StepDistributions d;
    task = net_.task_transition.observe_step(task, a, steps == 1 ? task_embed : nn::slice(task_embed, 0, t, 1), rng, d);
    out = append(out, task.hx, posterior_mean ? d.post_x.mean : task.sx);
    if (both) {
      dist = net_.distractor_transition.observe_step(dist, a, steps == 1 ? dist_embed : nn::slice(dist_embed, 0, t, 1),
                                                     state->distractor_rng, d);
      append(out, dist.hx, posterior_mean ? d.post_x.mean : dist.sx);
    } else {
      std::fill(out, out + (F - Ft), 0.0f);
    }
  }
  state->h_task.assign(task.hx.data(), task.hx.data() + task.hx.numel());
  state->s_task.assign(task.sx.data(), task.sx.data() + task.sx.numel());
  if (both) {
    state->h_dist.assign(dist.hx.data(), dist.hx.data() + dist.hx.numel());
    state->s_dist.assign(dist.sx.data(), dist.sx.data() + dist.sx.numel());
  }
}

void TiaFamily::decode(const float* features, int64_t count, uint8_t* images) const {
  decode_in_chunks(features, count, images, [&](Var rows) {
    const auto [ft, fd] = split_groups(rows);
    return std::pair(net_.compose(ft, fd).joint, 0.5f);
  });
}

std::vector<DecodeView> TiaFamily::decode_views() const {
  return {{"signal", "signal: task stream"},
          {"noise", "noise: distractor stream"},
          {"mask", "mask (white: task)"},
          {"noise_only", "distractor-only decoder"}};
}

void TiaFamily::decode_view(size_t view, const float* features, int64_t steps, uint8_t* images) const {
  if (view >= decode_views().size()) fail(DN_EINVAL, "decode view " + std::to_string(view) + " does not exist");
  decode_in_chunks(features, steps, images, [&](Var rows) {
    const auto [ft, fd] = split_groups(rows);
    if (view == 3) return std::pair(net_.distractor_only_decoder(fd), 0.5f);
    const TiaImages img = net_.compose(ft, fd);
    if (view == 2) return std::pair(img.mask, 0.0f);
    return std::pair(view == 0 ? img.task : img.distractor, 0.5f);
  });
}

std::pair<Var, Var> TiaFamily::split_groups(Var rows) const {
  const int64_t parts[2] = {signal_size(), feature_size() - signal_size()};
  const auto f = nn::split(rows, 1, parts);
  return {f[0], f[1]};
}

}  // namespace dn::model
