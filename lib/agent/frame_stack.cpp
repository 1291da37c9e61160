#include "agent/frame_stack.h"

#include <algorithm>
#include <cstring>
#include <string>

#include "core/error.h"

namespace dn::agent {

void stack_frames(const uint8_t* const* frames, int depth, int height, int width, uint8_t* out) {
  const size_t plane = static_cast<size_t>(height) * width;
  for (int k = 0; k < depth; ++k) {
    const uint8_t* f = frames[k];
    for (int c = 0; c < 3; ++c) {
      uint8_t* dst = out + (static_cast<size_t>(3 * k + c)) * plane;
      for (size_t p = 0; p < plane; ++p) dst[p] = f[3 * p + static_cast<size_t>(c)];
    }
  }
}

void stack_episode_frames(const uint8_t* frames, int64_t t, int depth, int height, int width, uint8_t* out) {
  const size_t frame_bytes = static_cast<size_t>(height) * width * 3;
  std::vector<const uint8_t*> pick(static_cast<size_t>(depth));
  for (int k = 0; k < depth; ++k)
    pick[static_cast<size_t>(k)] = frames + static_cast<size_t>(std::max<int64_t>(0, t - (depth - 1 - k))) * frame_bytes;
  stack_frames(pick.data(), depth, height, width, out);
}

FrameStack::FrameStack(int height, int width, int depth) : height_(height), width_(width), depth_(depth) {
  if (height < 1 || width < 1 || depth < 1) fail(DN_EINVAL, "frame stack: bad size (" + std::to_string(depth) + " frames)");
  frames_.assign(static_cast<size_t>(depth), std::vector<uint8_t>(static_cast<size_t>(height) * width * 3));
  stacked_.resize(static_cast<size_t>(height) * width * 3 * depth);
}

void FrameStack::reset(const uint8_t* first_frame) {
  for (auto& f : frames_) std::memcpy(f.data(), first_frame, f.size());
  restack();
}

void FrameStack::push(const uint8_t* frame) {
  std::rotate(frames_.begin(), frames_.begin() + 1, frames_.end());
  std::memcpy(frames_.back().data(), frame, frames_.back().size());
  restack();
}

void FrameStack::restack() {
  std::vector<const uint8_t*> pick;
  for (const auto& f : frames_) pick.push_back(f.data());
  stack_frames(pick.data(), depth_, height_, width_, stacked_.data());
}

}  // namespace dn::agent
