#include <doctest/doctest.h>

#include <algorithm>
#include <cstdlib>
#include <map>
#include <vector>

#include "core/error.h"
#include "core/rng.h"
#include "agent/frame_stack.h"
#include "train/augment.h"
#include "train/replay.h"

using dn::train::ReplayBatch;
using dn::train::ReplayBuffer;

namespace {
// An episode whose frame bytes, actions and rewards encode (episode, entry), so samples can be traced.
void add_episode(ReplayBuffer& r, int id, int steps) {
  std::vector<uint8_t> frame(r.frame_bytes());
  std::fill(frame.begin(), frame.end(), static_cast<uint8_t>(id * 16));
  r.begin_episode(frame.data());
  for (int t = 1; t <= steps; ++t) {
    std::fill(frame.begin(), frame.end(), static_cast<uint8_t>(id * 16 + t % 16));
    const float action[2] = {static_cast<float>(id), static_cast<float>(t)};
    r.add_step(action, static_cast<float>(id * 1000 + t), frame.data());
  }
  r.end_episode();
}
}  // namespace

TEST_CASE("replay: chunks are contiguous, aligned (a_{t-1}, r_t, o_t), and never cross episodes") {
  ReplayBuffer r(2, 2, 3, 2);
  add_episode(r, 1, 20);
  add_episode(r, 2, 9);
  add_episode(r, 3, 30);
  CHECK(r.total_steps() == 59);
  CHECK(r.complete_episodes() == 3);
  dn::Rng rng(1);
  ReplayBatch b;
  r.sample(64, 10, rng, b);
  for (int col = 0; col < 64; ++col) {
    // The frame byte encodes the episode, the reward the entry (the reset entry's reward is 0).
    const int episode = b.frames[static_cast<size_t>(col) * 12] / 16;
    const int first_entry = static_cast<int>(b.rewards[col]) % 1000;
    for (int t = 0; t < 10; ++t) {
      const size_t i = static_cast<size_t>(t) * 64 + col;
      const int entry = static_cast<int>(b.rewards[i]) % 1000;
      if (entry > 0) CHECK(static_cast<int>(b.rewards[i]) / 1000 == episode);
      CHECK(entry == first_entry + t);
      if (entry > 0) CHECK(b.actions[2 * i + 1] == static_cast<float>(entry));  // a_{t-1} stored with o_t
      CHECK(b.frames[i * 12] == static_cast<uint8_t>(episode * 16 + entry % 16));
    }
  }
}

TEST_CASE("replay: the first entry has zero action and reward, and an episode's last window is sampled") {
  ReplayBuffer r(1, 1, 1, 2);
  add_episode(r, 1, 5);  // 6 entries, chunk 4: starts 0, 1, 2 (the last window ends at the final entry)
  dn::Rng rng(2);
  ReplayBatch b;
  std::map<int, int> starts;
  for (int i = 0; i < 300; ++i) {
    r.sample(1, 4, rng, b);
    const int start = static_cast<int>(b.rewards[0]) % 1000;
    ++starts[start];
    if (start == 0) {
      CHECK(b.actions[0] == 0.0f);
      CHECK(b.actions[1] == 0.0f);
      CHECK(b.frames[0] == 16);  // the episode's first frame
    }
  }
  CHECK(starts.size() == 3);
  CHECK(starts.count(2) == 1);  // the final window
  for (const auto& [start, count] : starts) CHECK(count > 60);  // roughly uniform (100 expected)
}

TEST_CASE("replay: episodes are weighted by their number of chunk starts") {
  ReplayBuffer r(1, 1, 1, 2);
  add_episode(r, 1, 13);  // 14 entries, chunk 5: 10 starts
  add_episode(r, 2, 34);  // 35 entries: 31 starts
  dn::Rng rng(3);
  ReplayBatch b;
  r.sample(4100, 5, rng, b);
  int second = 0;
  for (int col = 0; col < 4100; ++col) second += b.frames[col] / 16 == 2;
  CHECK(second == doctest::Approx(4100.0 * 31 / 41).epsilon(0.05));
}

TEST_CASE("replay: misuse and short buffers are errors") {
  ReplayBuffer r(1, 1, 1, 2);
  const uint8_t f = 0;
  const float a[2] = {0, 0};
  CHECK_THROWS_AS(r.add_step(a, 0, &f), dn::Error);
  CHECK_THROWS_AS(r.end_episode(), dn::Error);
  r.begin_episode(&f);
  CHECK_THROWS_AS(r.begin_episode(&f), dn::Error);
  r.add_step(a, 1, &f);
  CHECK_FALSE(r.can_sample(2));  // the open episode is not sampled
  dn::Rng rng(0);
  ReplayBatch b;
  try {
    r.sample(1, 2, rng, b);
    FAIL("expected DN_ESTATE");
  } catch (const dn::Error& e) {
    CHECK(e.status() == DN_ESTATE);
  }
  r.end_episode();
  CHECK(r.can_sample(2));
  CHECK_FALSE(r.can_sample(3));
}

TEST_CASE("augment: shift_frames moves content by (dx, dy) and replicates the edges") {
  // A 4x3 two-channel frame whose pixel (x, y) holds (10 y + x, 100 + 10 y + x).
  const int H = 3, W = 4, C = 2;
  std::vector<uint8_t> frame(H * W * C);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) frame[(y * W + x) * C] = 10 * y + x, frame[(y * W + x) * C + 1] = 100 + 10 * y + x;
  std::vector<uint8_t> two = frame;
  two.insert(two.end(), frame.begin(), frame.end());
  dn::train::shift_frames(two.data(), 2, H, W, C, 1, -1);
  for (int f = 0; f < 2; ++f)
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const int sx = std::clamp(x - 1, 0, W - 1), sy = std::clamp(y + 1, 0, H - 1);
        CAPTURE(x);
        CAPTURE(y);
        CHECK(two[f * H * W * C + (y * W + x) * C] == 10 * sy + sx);
        CHECK(two[f * H * W * C + (y * W + x) * C + 1] == 100 + 10 * sy + sx);
      }
  std::vector<uint8_t> same = frame;
  dn::train::shift_frames(same.data(), 1, H, W, C, 0, 0);
  CHECK(same == frame);
}

TEST_CASE("augment: random_shift_chunks uses one offset per chunk, within the pad, from the given RNG") {
  // 64 chunks of 3 identical frames, each a single bright pixel at (4, 4) of a 9x9 image.
  const int H = 9, W = 9, C = 1, L = 3, B = 64, pad = 2;
  ReplayBatch batch;
  batch.chunk = L;
  batch.batch = B;
  batch.frames.assign(static_cast<size_t>(L) * B * H * W, 0);
  for (int i = 0; i < L * B; ++i) batch.frames[static_cast<size_t>(i) * H * W + 4 * W + 4] = 255;
  ReplayBatch original = batch;
  dn::Rng rng(5), unused(5);
  dn::train::random_shift_chunks(original, H, W, C, 0, unused);
  CHECK(original.frames == batch.frames);  // pad 0: nothing changes
  CHECK(unused.next_u64() == dn::Rng(5).next_u64());  // and nothing is drawn
  dn::train::random_shift_chunks(batch, H, W, C, pad, rng);
  std::map<std::pair<int, int>, int> offsets;
  for (int b = 0; b < B; ++b) {
    int where = -1;
    for (int t = 0; t < L; ++t) {
      const uint8_t* f = batch.frames.data() + (static_cast<size_t>(t) * B + b) * H * W;
      const int at = static_cast<int>(std::find(f, f + H * W, 255) - f);
      CHECK(std::count(f, f + H * W, 255) == 1);
      if (t == 0) where = at;
      CHECK(at == where);  // the same offset for every frame of the chunk
    }
    const int dx = where % W - 4, dy = where / W - 4;
    CHECK(std::abs(dx) <= pad);
    CHECK(std::abs(dy) <= pad);
    ++offsets[{dx, dy}];
  }
  CHECK(offsets.size() > 10);  // 25 possible offsets, 64 draws
  // The draws come from the RNG in order: the same seed gives the same shifts.
  ReplayBatch again;
  again.chunk = L;
  again.batch = B;
  again.frames.assign(static_cast<size_t>(L) * B * H * W, 0);
  for (int i = 0; i < L * B; ++i) again.frames[static_cast<size_t>(i) * H * W + 4 * W + 4] = 255;
  dn::Rng rng2(5);
  dn::train::random_shift_chunks(again, H, W, C, pad, rng2);
  CHECK(again.frames == batch.frames);
}

TEST_CASE("frame stack: channel 3k + c of the stack is colour c of frame k (oldest first), by pixel") {
  const int H = 3, W = 4;
  std::vector<std::vector<uint8_t>> frames(3, std::vector<uint8_t>(H * W * 3));
  for (int k = 0; k < 3; ++k)
    for (int p = 0; p < H * W; ++p)
      for (int c = 0; c < 3; ++c) frames[k][3 * p + c] = static_cast<uint8_t>(100 * k + 10 * c + p);
  const uint8_t* pick[3] = {frames[0].data(), frames[1].data(), frames[2].data()};
  std::vector<uint8_t> out(9 * H * W);
  dn::agent::stack_frames(pick, 3, H, W, out.data());
  for (int k = 0; k < 3; ++k)
    for (int c = 0; c < 3; ++c)
      for (int y = 0; y < H; ++y)
        for (int x = 0; x < W; ++x) CHECK(out[((3 * k + c) * H + y) * W + x] == 100 * k + 10 * c + (y * W + x));
  // Acting: the first frame fills every slot at reset; each push drops the oldest.
  dn::agent::FrameStack stack(H, W);
  stack.reset(frames[1].data());
  for (int k = 0; k < 3; ++k) CHECK(stack.observation()[(3 * k) * H * W] == 100);
  stack.push(frames[2].data());
  CHECK(stack.observation()[0] == 100);
  CHECK(stack.observation()[3 * H * W] == 100);
  CHECK(stack.observation()[6 * H * W] == 200);
  stack.push(frames[0].data());
  CHECK(stack.observation()[0] == 100);
  CHECK(stack.observation()[3 * H * W] == 200);
  CHECK(stack.observation()[6 * H * W] == 0);
}

TEST_CASE("replay: stacked transitions (o_j, a_j, r_{j+1}, o_{j+1}), frames before the start repeat frame 0") {
  ReplayBuffer r(2, 2, 3, 2);
  add_episode(r, 1, 6);
  add_episode(r, 2, 40);
  dn::Rng rng(3);
  dn::train::StackedBatch b;
  r.sample_stacked(500, 3, rng, b);
  const size_t stacked = 9 * 4;
  std::map<int, int> starts;
  REQUIRE(b.pixels.size() == 2 * 500 * stacked);
  for (int i = 0; i < 500; ++i) {
    const int episode = static_cast<int>(b.actions[2 * (500 + i)]);
    const int next = static_cast<int>(b.actions[2 * (500 + i) + 1]);  // a_j is stored with entry j + 1
    const int j = next - 1;
    // Row 0 is entry j's own: a_{j-1} and r_j (zero at the episode start).
    CHECK(b.actions[2 * i + 1] == static_cast<float>(j));
    CHECK(b.rewards[i] == (j == 0 ? 0.0f : static_cast<float>(episode * 1000 + j)));
    CHECK(b.rewards[500 + i] == static_cast<float>(episode * 1000 + j + 1));
    for (int k = 0; k < 3; ++k) {
      const int entry = std::max(0, j - 2 + k), next_entry = std::max(0, j + 1 - 2 + k);
      for (int c = 0; c < 3; ++c)
        for (int p = 0; p < 4; ++p) {
          CHECK(b.pixels[i * stacked + (3 * k + c) * 4 + p] == static_cast<uint8_t>(episode * 16 + entry % 16));
          CHECK(b.pixels[(500 + i) * stacked + (3 * k + c) * 4 + p] == static_cast<uint8_t>(episode * 16 + next_entry % 16));
        }
    }
    ++starts[episode * 100 + j];
  }
  CHECK(starts.count(100) == 1);  // j = 0 is drawn (its stack: frame 0 three times)
  CHECK(starts.count(105) == 1);  // the last transition of episode 1 (entries 5 -> 6)
  CHECK(starts.count(106) == 0);
  ReplayBuffer gray(2, 2, 1, 2);
  CHECK_THROWS_WITH_AS(gray.sample_stacked(1, 3, rng, b), doctest::Contains("RGB"), dn::Error);
}
