#include <doctest/doctest.h>

#include <map>
#include <vector>

#include "core/error.h"
#include "core/rng.h"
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
