// Random-shift augmentation of replay chunks (DrQ, Kostrikov et al. 2021, for sequences): every frame of
// a chunk moves by one integer offset, so the chunk's dynamics stay those of one (shifted) camera, and
// the world model sees each stored target at many image positions instead of one.
#pragma once

#include <cstdint>

#include "core/rng.h"
#include "train/replay.h"

namespace dn::train {

// Move `count` HWC uint8 frames in place by (dx, dy) pixels: out(x, y) = in(x - dx, y - dy), with the
// coordinates clamped to the image (edge pixels replicated, as a replicate-padded random crop).
void shift_frames(uint8_t* frames, int64_t count, int height, int width, int channels, int dx, int dy);

// Shift each chunk b of batch (frames [L, B, H, W, C]) by its own offset drawn uniformly from
// [-pad, pad]^2 (dx first, then dy, chunk by chunk). pad 0 draws nothing and changes nothing.
void random_shift_chunks(ReplayBatch& batch, int height, int width, int channels, int pad, Rng& rng);

}  // namespace dn::train
