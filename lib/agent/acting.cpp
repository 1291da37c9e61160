#include "agent/acting.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace dn::agent {

using nn::Var;

void ActingState::reset(const model::LatentSizes& s, int64_t action_dim) {
  hx.assign(static_cast<size_t>(s.x_belief), 0.0f);
  sx.assign(static_cast<size_t>(s.x_state), 0.0f);
  hy.assign(static_cast<size_t>(s.y_belief), 0.0f);
  sy.assign(static_cast<size_t>(s.y_state), 0.0f);
  hz.assign(static_cast<size_t>(s.z_belief), 0.0f);
  sz.assign(static_cast<size_t>(s.z_state), 0.0f);
  action.assign(static_cast<size_t>(action_dim), 0.0f);
}

namespace {
Var row(nn::Tape& tape, const std::vector<float>& v) {
  return v.empty() ? Var{} : tape.constant(nn::Shape{1, static_cast<int64_t>(v.size())}, v);
}
void copy_out(Var v, std::vector<float>& out) {
  if (v.valid()) out.assign(v.data(), v.data() + v.numel());
}
}  // namespace

void act(const model::WorldModel& model, const Actor& actor, ActingState& state, const uint8_t* frame, ActionMode mode,
         double exploration_noise, nn::Tape& tape, Rng& rng, float* action) {
  const auto& c = model.config();
  tape.clear();
  std::vector<float> image(static_cast<size_t>(3) * c.image_size * c.image_size);
  model::frames_to_model_input(frame, 1, c.image_size, image.data());
  const Var embedding = model.encoder()(tape.constant(nn::Shape{1, 3, c.image_size, c.image_size}, image));
  const model::LatentState prev{row(tape, state.hx), row(tape, state.sx), row(tape, state.hy),
                                row(tape, state.sy), row(tape, state.hz), row(tape, state.sz)};
  model::StepDistributions d;
  const model::LatentState post = model.transition().observe_step(prev, row(tape, state.action), embedding, rng, d);
  copy_out(post.hx, state.hx);
  copy_out(post.sx, state.sx);
  copy_out(post.hy, state.hy);
  copy_out(post.sy, state.sy);
  copy_out(post.hz, state.hz);
  copy_out(post.sz, state.sz);

  const model::Gaussian dist = actor.distribution(model::x_feature(post));
  const int64_t A = actor.action_dim();
  if (mode == ActionMode::Mean)
    for (int64_t i = 0; i < A; ++i) action[i] = std::tanh(dist.mean.data()[i]);
  else if (mode == ActionMode::Mode)
    tanh_normal_sample_mode(dist.mean.data(), dist.std.data(), A, 100, rng, action);
  else
    tanh_normal_sample(dist.mean.data(), dist.std.data(), A, rng, action);
  if (mode == ActionMode::Explore)
    for (int64_t i = 0; i < A; ++i)
      action[i] = static_cast<float>(std::clamp(action[i] + exploration_noise * rng.normal(), -1.0, 1.0));
  std::memcpy(state.action.data(), action, sizeof(float) * static_cast<size_t>(A));
}

ActionMode test_action_mode(const std::string& test_policy) {
  return test_policy == "mean" ? ActionMode::Mean : ActionMode::Mode;
}

std::vector<float> state_features(const ActingState& s, char part) {
  std::vector<float> out;
  auto append = [&](const std::vector<float>& a, const std::vector<float>& b) {
    out.insert(out.end(), a.begin(), a.end());
    out.insert(out.end(), b.begin(), b.end());
  };
  if (part == 'x') append(s.hx, s.sx);
  if (part == 'y') append(s.hy, s.sy);
  if (part == 'z') append(s.hz, s.sz);
  return out;
}

}  // namespace dn::agent
