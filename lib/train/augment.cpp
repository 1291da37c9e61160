#include "train/augment.h"

#include <algorithm>
#include <cstring>
#include <vector>

#include "core/error.h"

namespace dn::train {

void shift_frames(uint8_t* frames, int64_t count, int height, int width, int channels, int dx, int dy) {
  if (dx == 0 && dy == 0) return;
  const size_t row = static_cast<size_t>(width) * channels;
  std::vector<uint8_t> source(row * height);
  for (int64_t f = 0; f < count; ++f) {
    uint8_t* frame = frames + static_cast<size_t>(f) * source.size();
    std::memcpy(source.data(), frame, source.size());
    for (int y = 0; y < height; ++y) {
      const uint8_t* in_row = source.data() + row * std::clamp(y - dy, 0, height - 1);
      uint8_t* out = frame + row * y;
      for (int x = 0; x < width; ++x)
        std::memcpy(out + static_cast<size_t>(x) * channels,
                    in_row + static_cast<size_t>(std::clamp(x - dx, 0, width - 1)) * channels, channels);
    }
  }
}

void random_shift_chunks(ReplayBatch& batch, int height, int width, int channels, int pad, Rng& rng) {
  if (pad < 0) fail(DN_EINVAL, "random shift: pad must be >= 0");
  if (pad == 0) return;
  const size_t frame = static_cast<size_t>(height) * width * channels;
  if (batch.frames.size() != frame * batch.chunk * batch.batch)
    fail(DN_EINTERNAL, "random shift: the batch's frames do not match its image size");
  for (int b = 0; b < batch.batch; ++b) {
    const int dx = static_cast<int>(rng.below(2 * pad + 1)) - pad;
    const int dy = static_cast<int>(rng.below(2 * pad + 1)) - pad;
    for (int t = 0; t < batch.chunk; ++t)
      shift_frames(batch.frames.data() + (static_cast<size_t>(t) * batch.batch + b) * frame, 1, height, width, channels,
                   dx, dy);
  }
}

}  // namespace dn::train
