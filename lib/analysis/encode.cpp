#include "analysis/encode.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "core/error.h"
#include "core/rng.h"

namespace dn::analysis {

using nn::Var;

namespace {

constexpr int64_t kChunk = 50;  // frames encoded per tape

Var row(nn::Tape& tape, const std::vector<float>& v) {
  return v.empty() ? Var{} : tape.constant(nn::Shape{1, static_cast<int64_t>(v.size())}, v);
}

void copy_out(Var v, std::vector<float>& out) {
  if (v.valid()) out.assign(v.data(), v.data() + v.numel());
}

void append(std::vector<float>& out, Var a, Var b) {
  if (!a.valid()) return;
  out.insert(out.end(), a.data(), a.data() + a.numel());
  out.insert(out.end(), b.data(), b.data() + b.numel());
}

}  // namespace

Encoding encode_sequence(const model::WorldModel& model, const uint8_t* frames, const float* actions, int64_t steps,
                         uint64_t seed, bool posterior_mean) {
  if (steps < 1) fail(DN_EINVAL, "encode: steps must be >= 1");
  const auto& c = model.config();
  const auto& s = c.sizes;
  const int64_t S = c.image_size, A = c.action_dim, frame_bytes = 3 * S * S;
  Encoding e;
  e.steps = steps;
  e.x_dim = s.x_feature();
  e.y_dim = s.has_y() ? s.y_feature() : 0;
  e.z_dim = s.has_z() ? s.z_feature() : 0;
  e.x.reserve(static_cast<size_t>(steps * e.x_dim));
  e.y.reserve(static_cast<size_t>(steps * e.y_dim));
  e.z.reserve(static_cast<size_t>(steps * e.z_dim));

  std::vector<float> hx(s.x_belief, 0.0f), sx(s.x_state, 0.0f), hy, sy, hz, sz;
  if (s.has_y()) hy.assign(s.y_belief, 0.0f), sy.assign(s.y_state, 0.0f);
  if (s.has_z()) hz.assign(s.z_belief, 0.0f), sz.assign(s.z_state, 0.0f);
  std::vector<float> action(static_cast<size_t>(A), 0.0f), images;
  Rng rng;
  rng.reseed(seed);
  nn::Tape tape;
  for (int64_t t0 = 0; t0 < steps; t0 += kChunk) {
    const int64_t n = std::min(kChunk, steps - t0);
    tape.clear();
    images.resize(static_cast<size_t>(n * frame_bytes));
    model::frames_to_model_input(frames + t0 * frame_bytes, n, static_cast<int>(S), images.data());
    const Var embeddings = model.encoder()(tape.constant(nn::Shape{n, 3, S, S}, images));
    model::LatentState prev{row(tape, hx), row(tape, sx), row(tape, hy), row(tape, sy), row(tape, hz), row(tape, sz)};
    for (int64_t i = 0; i < n; ++i) {
      const int64_t t = t0 + i;
      if (t > 0) std::memcpy(action.data(), actions + t * A, sizeof(float) * static_cast<size_t>(A));
      model::StepDistributions d;
      const model::LatentState post =
          model.transition().observe_step(prev, row(tape, action), nn::slice(embeddings, 0, i, 1), rng, d);
      append(e.x, post.hx, posterior_mean ? d.post_x.mean : post.sx);
      if (s.has_y()) append(e.y, post.hy, posterior_mean ? d.post_y.mean : post.sy);
      if (s.has_z()) append(e.z, post.hz, posterior_mean ? d.post_z.mean : post.sz);
      prev = post;
    }
    copy_out(prev.hx, hx);
    copy_out(prev.sx, sx);
    copy_out(prev.hy, hy);
    copy_out(prev.sy, sy);
    copy_out(prev.hz, hz);
    copy_out(prev.sz, sz);
  }
  return e;
}

void decode_features(const model::WorldModel& model, const float* x, const float* y, const float* z, int64_t count,
                     uint8_t* images) {
  const auto& c = model.config();
  const auto& s = c.sizes;
  const int64_t S = c.image_size, xd = s.x_feature(), yd = s.has_y() ? s.y_feature() : 0,
                zd = s.has_z() ? s.z_feature() : 0, F = xd + yd + zd;
  if ((yd > 0 && !y) || (zd > 0 && !z) || !x) fail(DN_EINVAL, "decode: a feature part of the model is NULL");
  nn::Tape tape;
  std::vector<float> features;
  for (int64_t r0 = 0; r0 < count; r0 += kChunk) {
    const int64_t n = std::min(kChunk, count - r0);
    features.resize(static_cast<size_t>(n * F));
    for (int64_t r = 0; r < n; ++r) {
      float* f = features.data() + r * F;
      std::memcpy(f, x + (r0 + r) * xd, sizeof(float) * static_cast<size_t>(xd));
      if (yd) std::memcpy(f + xd, y + (r0 + r) * yd, sizeof(float) * static_cast<size_t>(yd));
      if (zd) std::memcpy(f + xd + yd, z + (r0 + r) * zd, sizeof(float) * static_cast<size_t>(zd));
    }
    tape.clear();
    const Var out = model.decoder()(tape.constant(nn::Shape{n, F}, features));  // [n, 3, S, S]
    const float* v = out.data();
    for (int64_t r = 0; r < n; ++r)
      for (int64_t ch = 0; ch < 3; ++ch)
        for (int64_t p = 0; p < S * S; ++p) {
          const float value = std::round((v[(r * 3 + ch) * S * S + p] + 0.5f) * 255.0f);
          images[((r0 + r) * S * S + p) * 3 + ch] = static_cast<uint8_t>(std::clamp(value, 0.0f, 255.0f));
        }
  }
}

}  // namespace dn::analysis
