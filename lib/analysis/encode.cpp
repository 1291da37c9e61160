#include "analysis/encode.h"

#include <algorithm>
#include <cstring>

#include "core/error.h"
#include "core/rng.h"

namespace dn::analysis {

namespace {
constexpr int64_t kChunk = 50;  // frames encoded per tape
}  // namespace

int64_t Encoding::width() const {
  int64_t w = 0;
  for (const auto& g : groups) w += g.size;
  return w;
}

std::vector<float> Encoding::group(size_t g) const {
  if (g >= groups.size()) return {};
  int64_t offset = 0;
  for (size_t i = 0; i < g; ++i) offset += groups[i].size;
  const int64_t W = width(), n = groups[g].size;
  std::vector<float> out(static_cast<size_t>(steps * n));
  for (int64_t t = 0; t < steps; ++t) std::copy_n(features.begin() + t * W + offset, n, out.begin() + t * n);
  return out;
}

Encoding encode_sequence(const model::WorldModelFamily& model, const uint8_t* frames, const float* actions, int64_t steps,
                         uint64_t seed, bool posterior_mean) {
  if (steps < 1) fail(DN_EINVAL, "encode: steps must be >= 1");
  const int64_t S = model.image_size(), A = model.action_dim(), frame_bytes = 3 * S * S;
  Encoding e;
  e.steps = steps;
  e.groups = model.feature_groups();
  e.features.resize(static_cast<size_t>(steps * e.width()));
  std::vector<float> chunk_actions;
  Rng rng;
  rng.reseed(seed);
  nn::Tape tape;
  const auto state = model.start_episode();
  for (int64_t t0 = 0; t0 < steps; t0 += kChunk) {
    const int64_t n = std::min(kChunk, steps - t0);
    chunk_actions.assign(actions + t0 * A, actions + (t0 + n) * A);
    if (t0 == 0) std::fill_n(chunk_actions.begin(), A, 0.0f);  // the episode starts from a zero action
    model.filter(*state, frames + t0 * frame_bytes, chunk_actions.data(), n, posterior_mean, tape, rng,
                 e.features.data() + t0 * e.width());
  }
  return e;
}

void decode_features(const model::WorldModelFamily& model, const float* features, int64_t count, uint8_t* images) {
  if (!features) fail(DN_EINVAL, "decode: features are NULL");
  model.decode(features, count, images);
}

}  // namespace dn::analysis
