#include "model/rssm_family.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/error.h"

namespace dn::model {

using nn::Var;

namespace {

struct RssmFilterState final : FilterState {
  std::vector<float> hx, sx, hy, sy, hz, sz;  // the last posterior (empty parts: absent latents)
};

Var row(nn::Tape& tape, const std::vector<float>& v) {
  return v.empty() ? Var{} : tape.constant(nn::Shape{1, static_cast<int64_t>(v.size())}, v);
}

void copy_out(Var v, std::vector<float>& out) {
  if (v.valid()) out.assign(v.data(), v.data() + v.numel());
}

float* append(float* out, Var a, Var b) {
  if (!a.valid()) return out;
  out = std::copy_n(a.data(), a.numel(), out);
  return std::copy_n(b.data(), b.numel(), out);
}

}  // namespace

RssmFamily::RssmFamily(const FamilyConfig& c, Rng& init)
    : kind_(c.kind),
      model_(c.network, init),
      optimizer_(model_.parameters(), nn::AdamOptions{.lr = c.lr, .eps = c.adam_eps}),
      grad_clip_(c.grad_clip) {
  const LatentSizes& s = c.network.sizes;
  groups_.push_back({"x", s.x_feature()});
  if (s.has_y()) groups_.push_back({"y", s.y_feature()});
  if (s.has_z()) groups_.push_back({"z", s.z_feature()});
}

ModelStep RssmFamily::step(nn::Tape& tape, const SequenceBatch& batch, Rng& rng, bool update) {
  tape.clear();
  if (update) optimizer_.zero_grad();
  const ObserveResult r = model_.observe(tape, batch, rng);
  ModelStep out;
  if (update) {
    tape.backward(r.loss);
    out.grad_norm = nn::clip_grad_norm(model_.parameters(), grad_clip_, gradient_sync_);
    optimizer_.step();
  }
  const LossTerms& t = r.terms;
  out.terms = {{"loss/total", t.total},     {"loss/obs", t.obs_nll},   {"loss/reward", t.reward_nll},
               {"loss/kl_x", t.kl_x},       {"loss/kl_y", t.kl_y},     {"loss/kl_z", t.kl_z},
               {"mse/obs", t.obs_mse},      {"mse/reward", t.reward_mse}, {"mse/reward_x", t.reward_x_mse}};
  // The posterior x features of every (t, b), copied off the tape before it is reused.
  const LatentSizes& s = model_.config().sizes;
  out.signal.resize(r.posteriors.size() * static_cast<size_t>(batch.batch * s.x_feature()));
  float* dst = out.signal.data();
  for (const auto& post : r.posteriors)
    for (int64_t b = 0; b < batch.batch; ++b) {
      dst = std::copy_n(post.hx.data() + b * s.x_belief, s.x_belief, dst);
      dst = std::copy_n(post.sx.data() + b * s.x_state, s.x_state, dst);
    }
  return out;
}

Var RssmFamily::imagine_step(Var signal, Var action, Rng& rng) const {
  const LatentSizes& s = model_.config().sizes;
  const int64_t parts[2] = {s.x_belief, s.x_state};
  auto hs = nn::split(signal, 1, parts);
  model_.transition().imagine_step(hs[0], hs[1], action, rng);
  return nn::concat({hs[0], hs[1]}, 1);
}

std::unique_ptr<FilterState> RssmFamily::start_episode(FilterScope) const {
  const LatentSizes& s = model_.config().sizes;
  auto state = std::make_unique<RssmFilterState>();
  state->hx.assign(static_cast<size_t>(s.x_belief), 0.0f);
  state->sx.assign(static_cast<size_t>(s.x_state), 0.0f);
  if (s.has_y()) state->hy.assign(static_cast<size_t>(s.y_belief), 0.0f), state->sy.assign(static_cast<size_t>(s.y_state), 0.0f);
  if (s.has_z()) state->hz.assign(static_cast<size_t>(s.z_belief), 0.0f), state->sz.assign(static_cast<size_t>(s.z_state), 0.0f);
  return state;
}

void RssmFamily::filter(FilterState& base, const uint8_t* frames, const float* actions, int64_t steps, bool posterior_mean,
                        nn::Tape& tape, Rng& rng, float* features) const {
  auto* state = dynamic_cast<RssmFilterState*>(&base);
  if (!state) fail(DN_EINVAL, "filter: the state was made by another world-model family");
  if (steps < 1) return;
  const auto& c = model_.config();
  const int64_t S = c.image_size, A = c.action_dim;
  tape.clear();
  std::vector<float> images(static_cast<size_t>(steps * 3 * S * S));
  frames_to_model_input(frames, steps, static_cast<int>(S), images.data());
  const Var embeddings = model_.encoder()(tape.constant(nn::Shape{steps, 3, S, S}, images));
  LatentState prev{row(tape, state->hx), row(tape, state->sx), row(tape, state->hy),
                   row(tape, state->sy), row(tape, state->hz), row(tape, state->sz)};
  const Var action_rows = tape.constant(nn::Shape{steps, A}, std::vector<float>(actions, actions + steps * A));
  float* out = features;
  for (int64_t t = 0; t < steps; ++t) {
    StepDistributions d;
    const Var embedding = steps == 1 ? embeddings : nn::slice(embeddings, 0, t, 1);
    const LatentState post = model_.transition().observe_step(prev, nn::slice(action_rows, 0, t, 1), embedding, rng, d);
    out = append(out, post.hx, posterior_mean ? d.post_x.mean : post.sx);
    out = append(out, post.hy, posterior_mean ? d.post_y.mean : post.sy);
    out = append(out, post.hz, posterior_mean ? d.post_z.mean : post.sz);
    prev = post;
  }
  copy_out(prev.hx, state->hx);
  copy_out(prev.sx, state->sx);
  copy_out(prev.hy, state->hy);
  copy_out(prev.sy, state->sy);
  copy_out(prev.hz, state->hz);
  copy_out(prev.sz, state->sz);
}

void RssmFamily::decode(const float* features, int64_t count, uint8_t* images) const {
  decode_in_chunks(features, count, images, [&](Var rows) { return std::pair(model_.decoder()(rows), 0.5f); });
}

}  // namespace dn::model
