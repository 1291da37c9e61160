// Replay buffer of whole episodes stored as uint8 frames, sampling fixed-length chunks that never cross
// an episode boundary (algorithm.md §3). Entry 0 of an episode is (action 0, reward 0, first frame);
// entry t > 0 holds (a_{t-1}, r_t, o_t), the alignment the world model trains on.
//
// Sampling: an episode of N entries is chosen with probability proportional to the number of chunk
// starts it has, N - L + 1, and the start uniformly in [0, N - L]. The official code draws the start in
// [0, N - L) and weights by N - L, so it never samples an episode's final window: an off-by-one that we
// fix. Only complete episodes are sampled, as in the official code.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "core/rng.h"

namespace dn::train {

// Chunks of stacked frames (the pixel SAC baselines): B windows of L consecutive entries j .. j + L - 1,
// time-major like a ReplayBatch (agent::PolicyBatch reads them so), each observation the `depth` frames
// ending at it (agent/frame_stack.h). L = 2: transitions (o_j, a_j, r_{j+1}, o_{j+1}).
struct StackedBatch {
  int batch = 0, depth = 0, window = 0;
  std::vector<uint8_t> pixels;  // [L, B, 3 * depth, H, W]: row t the o_{j+t}
  std::vector<float> actions;   // [L, B, A]: row t a_{j+t-1} (entry j + t's; zero at an episode start)
  std::vector<float> rewards;   // [L, B]: row t r_{j+t}
};

struct ReplayBatch {
  int chunk = 0, batch = 0;
  std::vector<uint8_t> frames;  // [L, B, H, W, C]
  std::vector<float> actions;   // [L, B, A]
  std::vector<float> rewards;   // [L, B]
};

class ReplayBuffer {
 public:
  ReplayBuffer(int height, int width, int channels, int action_dim);

  void begin_episode(const uint8_t* first_frame);
  void add_step(const float* action, float reward, const uint8_t* frame);
  // Mark the open episode complete (sampleable).
  void end_episode();

  int frame_bytes() const { return frame_bytes_; }
  int action_dim() const { return action_dim_; }
  int64_t complete_episodes() const { return static_cast<int64_t>(episodes_.size()) - (open_ ? 1 : 0); }
  int64_t total_steps() const { return steps_; }  // agent steps over all episodes
  // True when some complete episode has a chunk of this length.
  bool can_sample(int chunk) const;
  // Throws DN_ESTATE when no complete episode is long enough.
  void sample(int batch, int chunk, Rng& rng, ReplayBatch& out) const;
  // B windows drawn like chunks of `window` (uniform over every start of every complete episode), their
  // observations stacked from the RGB frames stored (never stored stacked: a third of the memory, the same
  // bytes). Throws DN_ESTATE without a complete episode of 2 entries, DN_EINVAL for non-RGB records.
  void sample_stacked(int batch, int depth, Rng& rng, StackedBatch& out, int window = 2) const;

  struct Episode {
    std::vector<uint8_t> frames;
    std::vector<float> actions;
    std::vector<float> rewards;
    int64_t size() const { return static_cast<int64_t>(rewards.size()); }
  };
  const std::vector<Episode>& episodes() const { return episodes_; }
  bool has_open_episode() const { return open_; }
  // Replace the contents (checkpoint restore): complete episodes only.
  void restore(std::vector<Episode> episodes);

 private:
  // Chunk starts of every complete episode, cumulative: one uniform draw below the total picks one.
  std::vector<int64_t> chunk_starts(int chunk) const;
  std::pair<size_t, int64_t> pick_chunk(const std::vector<int64_t>& cumulative, Rng& rng) const;

  int height_, width_, channels_, action_dim_, frame_bytes_;
  std::vector<Episode> episodes_;
  bool open_ = false;
  int64_t steps_ = 0;
};

}  // namespace dn::train
