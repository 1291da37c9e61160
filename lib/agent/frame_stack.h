// Frame stacking for the pixel SAC baselines (baselines.md §0): an observation is the last `depth` RGB
// frames concatenated along channels, oldest first, channel-major like the official replays: [3 * depth,
// H, W] uint8, channel 3k + c holding colour c of frame k. At an episode's start the first frame fills
// every slot (frames before it repeat it).
#pragma once

#include <cstdint>
#include <vector>

namespace dn::agent {

// One stacked observation from `depth` HWC RGB frames (frames[0] the oldest), written CHW to out.
void stack_frames(const uint8_t* const* frames, int depth, int height, int width, uint8_t* out);

// The stack of an episode's step t from its HWC frames [n, H, W, 3] (frame 0 repeated before the start).
void stack_episode_frames(const uint8_t* frames, int64_t t, int depth, int height, int width, uint8_t* out);

// The acting side: the last `depth` frames of the current episode.
class FrameStack {
 public:
  FrameStack(int height, int width, int depth = 3);
  void reset(const uint8_t* first_frame);  // HWC RGB; fills every slot
  void push(const uint8_t* frame);          // drops the oldest
  // The stacked observation [3 * depth, H, W].
  const std::vector<uint8_t>& observation() const { return stacked_; }
  int depth() const { return depth_; }

 private:
  void restack();
  int height_, width_, depth_;
  std::vector<std::vector<uint8_t>> frames_;  // oldest first
  std::vector<uint8_t> stacked_;
};

}  // namespace dn::agent
