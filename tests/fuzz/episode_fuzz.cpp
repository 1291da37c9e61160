// libFuzzer target: a replay episode file as resume reads it (load_episode, then the replay buffer's
// restore and a sampled batch), for a pixel run (reacher's 64x64x3 frames, 2 actions) and for a state
// run (6 state floats). Every input must load or throw dn::Error; what loads must be finite and sample
// chunks inside the buffer. Build and run: tests/fuzz/run_fuzz.sh.
#include <unistd.h>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string_view>
#include <string>

#include "core/error.h"
#include "core/file_io.h"
#include "core/rng.h"
#include "train/checkpoint.h"
#include "train/replay.h"

namespace {
namespace fs = std::filesystem;

void sample_from(const dn::train::ReplayBuffer::Episode& e, int height, int width, int channels, int action_dim) {
  for (float v : e.actions)
    if (!std::isfinite(v)) __builtin_trap();
  for (float v : e.rewards)
    if (!std::isfinite(v)) __builtin_trap();
  dn::train::ReplayBuffer replay(height, width, channels, action_dim);
  replay.restore({e});
  const int chunk = 4;
  if (!replay.can_sample(chunk)) return;
  dn::Rng rng(7);
  dn::train::ReplayBatch batch;
  replay.sample(3, chunk, rng, batch);
  if (batch.frames.size() != static_cast<size_t>(chunk) * 3 * height * width * channels) __builtin_trap();
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const std::string path =
      (fs::temp_directory_path() / ("denoise-fuzz-episode-" + std::to_string(::getpid()) + ".safetensors")).string();
  dn::write_file(path, std::string_view(reinterpret_cast<const char*>(data), size));
  // reacher_easy: 2 actions, 6 state floats, 64x64 RGB frames.
  const dn::envs::EnvInfo info{2, 64, 64, 3, 6, 0, 1000, 1, 0.02, 0.01};
  try {
    sample_from(dn::train::load_episode(path, info, false), 64, 64, 3, 2);
  } catch (const dn::Error&) {
  }
  try {
    // A state run's replay holds float32 states as its "frames": 6 floats = 24 bytes, 1 x 24 x 1.
    sample_from(dn::train::load_episode(path, info, true), 1, 24, 1, 2);
  } catch (const dn::Error&) {
  }
  return 0;
}
