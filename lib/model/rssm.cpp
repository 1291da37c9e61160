#include "model/rssm.h"

#include "nn/distributions.h"

namespace dn::model {

using nn::Var;

namespace {
template <typename T>
std::unique_ptr<T> make_if(bool enabled, auto&&... args) {
  return enabled ? std::make_unique<T>(args...) : nullptr;
}
}  // namespace

Transition::Transition(const LatentSizes& s, int64_t action_dim, int64_t embedding_size, float min_std, Rng& init)
    : sizes_(s),
      min_std_(min_std),
      x_in_(s.x_state + action_dim, s.x_belief, init),
      x_gru_(s.x_belief, s.x_belief, init),
      x_hidden_(s.x_belief, s.x_belief, init),
      x_out_(s.x_belief, 2 * s.x_state, init),
      y_in_(make_if<nn::Linear>(s.has_y(), s.y_state, s.y_belief, init)),
      y_hidden_(make_if<nn::Linear>(s.has_y(), s.y_belief, s.y_belief, init)),
      y_out_(make_if<nn::Linear>(s.has_y(), s.y_belief, 2 * s.y_state, init)),
      y_gru_(make_if<nn::GRUCell>(s.has_y(), s.y_belief, s.y_belief, init)),
      z_in_(make_if<nn::Linear>(s.has_z(),
                                s.x_feature() + s.z_state + action_dim + (s.z_prior_uses_y ? s.y_feature() : 0),
                                s.z_belief, init)),
      z_in2_(make_if<nn::Linear>(s.has_z(), s.z_belief, s.z_belief, init)),
      z_hidden_(make_if<nn::Linear>(s.has_z(), s.z_belief, s.z_belief, init)),
      z_out_(make_if<nn::Linear>(s.has_z(), s.z_belief, 2 * s.z_state, init)),
      z_gru_(make_if<nn::GRUCell>(s.has_z(), s.z_belief, s.z_belief, init)),
      // The joint posterior's hidden width is xb + yb, not transition.hidden_size (§1.3).
      post_hidden_(s.x_belief + s.y_belief + s.z_belief + s.z_state + embedding_size, s.x_belief + s.y_belief, init),
      post_out_(s.x_belief + s.y_belief, 2 * s.x_state + 2 * s.y_state, init),
      z_post_hidden_(make_if<nn::Linear>(s.has_z(), s.x_feature() + s.y_feature() + s.z_belief + embedding_size,
                                         s.z_belief, init)),
      z_post_out_(make_if<nn::Linear>(s.has_z(), s.z_belief, 2 * s.z_state, init)) {
  register_module("x_prior_in", x_in_);
  register_module("x_gru", x_gru_);
  register_module("x_prior_hidden", x_hidden_);
  register_module("x_prior_out", x_out_);
  if (s.has_y()) {
    register_module("y_prior_in", *y_in_);
    register_module("y_gru", *y_gru_);
    register_module("y_prior_hidden", *y_hidden_);
    register_module("y_prior_out", *y_out_);
  }
  if (s.has_z()) {
    register_module("z_prior_in", *z_in_);
    register_module("z_prior_in2", *z_in2_);
    register_module("z_gru", *z_gru_);
    register_module("z_prior_hidden", *z_hidden_);
    register_module("z_prior_out", *z_out_);
  }
  register_module("xy_posterior_hidden", post_hidden_);
  register_module("xy_posterior_out", post_out_);
  if (s.has_z()) {
    register_module("z_posterior_hidden", *z_post_hidden_);
    register_module("z_posterior_out", *z_post_out_);
  }
}

LatentState Transition::initial_state(nn::Tape& tape, int64_t batch) const {
  LatentState s;
  s.hx = tape.full(nn::Shape{batch, sizes_.x_belief}, 0.0f);
  s.sx = tape.full(nn::Shape{batch, sizes_.x_state}, 0.0f);
  if (sizes_.has_y()) {
    s.hy = tape.full(nn::Shape{batch, sizes_.y_belief}, 0.0f);
    s.sy = tape.full(nn::Shape{batch, sizes_.y_state}, 0.0f);
  }
  if (sizes_.has_z()) {
    s.hz = tape.full(nn::Shape{batch, sizes_.z_belief}, 0.0f);
    s.sz = tape.full(nn::Shape{batch, sizes_.z_state}, 0.0f);
  }
  return s;
}

Gaussian Transition::gaussian(Var mean, Var raw_std) const { return {mean, nn::softplus(raw_std) + min_std_}; }

Gaussian Transition::head(const nn::Linear& hidden, const nn::Linear& out, Var belief) const {
  const auto halves = nn::chunk(out(hidden(belief, nn::Activation::elu)), 2, 1);
  return gaussian(halves[0], halves[1]);
}

Var Transition::x_prior_belief(Var hx, Var sx, Var action) const {
  return x_gru_(x_in_(nn::concat({sx, action}, 1), nn::Activation::elu), hx);
}

LatentState Transition::observe_step(const LatentState& prev, Var action, Var embedding, Rng& rng,
                                     StepDistributions& d) const {
  LatentState next;
  // Priors (§1.2).
  next.hx = x_prior_belief(prev.hx, prev.sx, action);
  d.prior_x = head(x_hidden_, x_out_, next.hx);
  if (sizes_.has_y()) {
    next.hy = (*y_gru_)((*y_in_)(prev.sy, nn::Activation::elu), prev.hy);
    d.prior_y = head(*y_hidden_, *y_out_, next.hy);
  }
  // Joint x/y posterior from [h^x_t, h^y_t, h^z_{t-1}, s^z_{t-1}, e_t] (§1.3).
  std::vector<Var> inputs{next.hx};
  if (sizes_.has_y()) inputs.push_back(next.hy);
  if (sizes_.has_z()) {
    inputs.push_back(prev.hz);
    inputs.push_back(prev.sz);
  }
  inputs.push_back(embedding);
  const auto halves = nn::chunk(post_out_(post_hidden_(nn::concat(inputs, 1), nn::Activation::elu)), 2, 1);
  if (sizes_.has_y()) {
    const int64_t sizes[2] = {sizes_.x_state, sizes_.y_state};
    const auto means = nn::split(halves[0], 1, sizes), stds = nn::split(halves[1], 1, sizes);
    d.post_x = gaussian(means[0], stds[0]);
    d.post_y = gaussian(means[1], stds[1]);
    next.sx = nn::normal_rsample(d.post_x.mean, d.post_x.std, rng);
    next.sy = nn::normal_rsample(d.post_y.mean, d.post_y.std, rng);
  } else {
    d.post_x = gaussian(halves[0], halves[1]);
    next.sx = nn::normal_rsample(d.post_x.mean, d.post_x.std, rng);
  }
  if (sizes_.has_z()) {
    // z prior from [h^x_t, s^x_t, s^z_{t-1}, a_{t-1}, (h^y_t, s^y_t)] with the posterior x, y samples.
    std::vector<Var> zin{next.hx, next.sx, prev.sz, action};
    if (sizes_.z_prior_uses_y) {
      zin.push_back(next.hy);
      zin.push_back(next.sy);
    }
    const Var u = (*z_in2_)((*z_in_)(nn::concat(zin, 1), nn::Activation::elu), nn::Activation::elu);
    next.hz = (*z_gru_)(u, prev.hz);
    d.prior_z = head(*z_hidden_, *z_out_, next.hz);
    std::vector<Var> pin{next.hx, next.sx};
    if (sizes_.has_y()) {
      pin.push_back(next.hy);
      pin.push_back(next.sy);
    }
    pin.push_back(next.hz);
    pin.push_back(embedding);
    d.post_z = head(*z_post_hidden_, *z_post_out_, nn::concat(pin, 1));
    next.sz = nn::normal_rsample(d.post_z.mean, d.post_z.std, rng);
  }
  return next;
}

void Transition::imagine_step(Var& hx, Var& sx, Var action, Rng& rng) const {
  hx = x_prior_belief(hx, sx, action);
  const Gaussian prior = head(x_hidden_, x_out_, hx);
  sx = nn::normal_rsample(prior.mean, prior.std, rng);
}

std::vector<nn::Parameter*> Transition::x_prior_parameters() const {
  std::vector<nn::Parameter*> out;
  for (const nn::Module* m : std::initializer_list<const nn::Module*>{&x_in_, &x_gru_, &x_hidden_, &x_out_})
    for (nn::Parameter* p : m->parameters()) out.push_back(p);
  return out;
}

Var x_feature(const LatentState& s) { return nn::concat({s.hx, s.sx}, 1); }
Var y_feature(const LatentState& s) { return nn::concat({s.hy, s.sy}, 1); }

Var full_feature(const LatentState& s) {
  std::vector<Var> parts{s.hx, s.sx};
  if (s.sy.valid()) {
    parts.push_back(s.hy);
    parts.push_back(s.sy);
  }
  if (s.sz.valid()) {
    parts.push_back(s.hz);
    parts.push_back(s.sz);
  }
  return nn::concat(parts, 1);
}

}  // namespace dn::model
