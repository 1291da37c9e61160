#include "train/replay.h"

#include <algorithm>
#include <cstring>
#include <string>

#include "agent/frame_stack.h"
#include "core/error.h"

namespace dn::train {

ReplayBuffer::ReplayBuffer(int height, int width, int channels, int action_dim)
    : height_(height), width_(width), channels_(channels), action_dim_(action_dim), frame_bytes_(height * width * channels) {
  if (height < 1 || width < 1 || channels < 1 || action_dim < 1) fail(DN_EINVAL, "replay buffer: bad frame or action size");
}

void ReplayBuffer::begin_episode(const uint8_t* first_frame) {
  if (open_) fail(DN_ESTATE, "replay buffer: begin_episode while an episode is open");
  Episode e;
  e.frames.assign(first_frame, first_frame + frame_bytes_);
  e.actions.assign(static_cast<size_t>(action_dim_), 0.0f);
  e.rewards.push_back(0.0f);
  episodes_.push_back(std::move(e));
  open_ = true;
}

void ReplayBuffer::add_step(const float* action, float reward, const uint8_t* frame) {
  if (!open_) fail(DN_ESTATE, "replay buffer: add_step without an open episode");
  Episode& e = episodes_.back();
  e.frames.insert(e.frames.end(), frame, frame + frame_bytes_);
  e.actions.insert(e.actions.end(), action, action + action_dim_);
  e.rewards.push_back(reward);
  ++steps_;
}

void ReplayBuffer::end_episode() {
  if (!open_) fail(DN_ESTATE, "replay buffer: end_episode without an open episode");
  open_ = false;
}

bool ReplayBuffer::can_sample(int chunk) const {
  const size_t complete = static_cast<size_t>(complete_episodes());
  for (size_t i = 0; i < complete; ++i)
    if (episodes_[i].size() >= chunk) return true;
  return false;
}

std::vector<int64_t> ReplayBuffer::chunk_starts(int chunk) const {
  const size_t complete = static_cast<size_t>(complete_episodes());
  std::vector<int64_t> cumulative(complete);
  int64_t total = 0;
  for (size_t i = 0; i < complete; ++i) {
    total += std::max<int64_t>(0, episodes_[i].size() - chunk + 1);
    cumulative[i] = total;
  }
  if (total == 0)
    fail(DN_ESTATE, "replay buffer: no complete episode has " + std::to_string(chunk) + " entries to sample");
  return cumulative;
}

std::pair<size_t, int64_t> ReplayBuffer::pick_chunk(const std::vector<int64_t>& cumulative, Rng& rng) const {
  // One uniform draw over all chunk starts picks the episode (weight N - L + 1) and the start.
  const int64_t pick = static_cast<int64_t>(rng.below(static_cast<uint64_t>(cumulative.back())));
  const size_t e = static_cast<size_t>(std::upper_bound(cumulative.begin(), cumulative.end(), pick) - cumulative.begin());
  return {e, pick - (e == 0 ? 0 : cumulative[e - 1])};
}

void ReplayBuffer::sample(int batch, int chunk, Rng& rng, ReplayBatch& out) const {
  const std::vector<int64_t> cumulative = chunk_starts(chunk);
  out.chunk = chunk;
  out.batch = batch;
  out.frames.resize(static_cast<size_t>(chunk) * batch * frame_bytes_);
  out.actions.resize(static_cast<size_t>(chunk) * batch * action_dim_);
  out.rewards.resize(static_cast<size_t>(chunk) * batch);
  for (int b = 0; b < batch; ++b) {
    const auto [e, start] = pick_chunk(cumulative, rng);
    const Episode& ep = episodes_[e];
    for (int t = 0; t < chunk; ++t) {
      const size_t src = static_cast<size_t>(start + t), dst = static_cast<size_t>(t) * batch + b;
      std::memcpy(&out.frames[dst * frame_bytes_], &ep.frames[src * frame_bytes_], frame_bytes_);
      std::memcpy(&out.actions[dst * action_dim_], &ep.actions[src * action_dim_], sizeof(float) * action_dim_);
      out.rewards[dst] = ep.rewards[src];
    }
  }
}

void ReplayBuffer::sample_stacked(int batch, int depth, Rng& rng, StackedBatch& out, int window) const {
  if (channels_ != 3) fail(DN_EINVAL, "replay buffer: stacked sampling needs RGB frames, not " + std::to_string(channels_) + " channels");
  if (depth < 1 || window < 2) fail(DN_EINVAL, "replay buffer: frame stack depth must be >= 1 and the window >= 2");
  const std::vector<int64_t> cumulative = chunk_starts(window);
  const size_t stacked = static_cast<size_t>(frame_bytes_) * depth, L = static_cast<size_t>(window), B = static_cast<size_t>(batch);
  out.batch = batch;
  out.depth = depth;
  out.window = window;
  out.pixels.resize(L * stacked * B);
  out.actions.resize(L * B * action_dim_);
  out.rewards.resize(L * B);
  for (size_t b = 0; b < B; ++b) {
    const auto [e, j] = pick_chunk(cumulative, rng);
    const Episode& ep = episodes_[e];
    // Entry j + t holds (a_{j+t-1}, r_{j+t}, o_{j+t}).
    for (size_t t = 0; t < L; ++t) {
      const size_t row = t * B + b, entry = static_cast<size_t>(j) + t;
      agent::stack_episode_frames(ep.frames.data(), static_cast<int64_t>(entry), depth, height_, width_, &out.pixels[row * stacked]);
      std::memcpy(&out.actions[row * action_dim_], &ep.actions[entry * action_dim_], sizeof(float) * action_dim_);
      out.rewards[row] = ep.rewards[entry];
    }
  }
}

void ReplayBuffer::restore(std::vector<Episode> episodes) {
  int64_t steps = 0;
  for (const auto& e : episodes) {
    if (e.size() < 1 || e.frames.size() != static_cast<size_t>(e.size()) * frame_bytes_ ||
        e.actions.size() != static_cast<size_t>(e.size()) * action_dim_)
      fail(DN_EFORMAT, "replay restore: an episode's frame, action and reward counts disagree");
    steps += e.size() - 1;
  }
  episodes_ = std::move(episodes);
  open_ = false;
  steps_ = steps;
}

}  // namespace dn::train
