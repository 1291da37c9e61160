// Seeded random streams. Every random choice in denoise flows from an explicit seed through these:
// no global RNG. Child streams are derived from (root seed, stream id) with SplitMix64, so the mapping
// is stable across versions and independent of call order.
#pragma once

#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <vector>

namespace dn {

// SplitMix64 step (Steele, Lea, Flood 2014): a bijective mixer used to seed and split streams.
inline uint64_t splitmix64(uint64_t& state) {
  uint64_t z = (state += 0x9E3779B97F4A7C15ull);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// The seed of child stream `stream_id` of `root`.
inline uint64_t derive_seed(uint64_t root, uint64_t stream_id) {
  uint64_t s = root;
  uint64_t a = splitmix64(s);
  uint64_t t = a ^ (stream_id * 0xD6E8FEB86659FD93ull);
  return splitmix64(t);
}

// xoshiro256** (Blackman, Vigna 2018): fast, 256-bit state, good statistical quality.
class Rng {
 public:
  explicit Rng(uint64_t seed = 0) { reseed(seed); }

  void reseed(uint64_t seed) {
    uint64_t s = seed;
    for (auto& w : state_) w = splitmix64(s);
    has_spare_normal_ = false;
  }

  uint64_t next_u64() {
    const uint64_t result = rotl(state_[1] * 5, 7) * 9;
    const uint64_t t = state_[1] << 17;
    state_[2] ^= state_[0];
    state_[3] ^= state_[1];
    state_[1] ^= state_[2];
    state_[0] ^= state_[3];
    state_[2] ^= t;
    state_[3] = rotl(state_[3], 45);
    return result;
  }

  // Uniform in [0, 1) with 53 random bits.
  double uniform() { return static_cast<double>(next_u64() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }

  // Uniform integer in [0, n), unbiased (Lemire's method with rejection).
  uint64_t below(uint64_t n) {
    if (n == 0) return 0;
    for (;;) {
      const unsigned __int128 m = static_cast<unsigned __int128>(next_u64()) * n;
      const uint64_t low = static_cast<uint64_t>(m);
      if (low >= n || low >= (-n) % n) return static_cast<uint64_t>(m >> 64);
    }
  }

  // Standard normal by the polar Box-Muller method (pairs cached).
  double normal() {
    if (has_spare_normal_) {
      has_spare_normal_ = false;
      return spare_normal_;
    }
    double u, v, s;
    do {
      u = 2.0 * uniform() - 1.0;
      v = 2.0 * uniform() - 1.0;
      s = u * u + v * v;
    } while (s >= 1.0 || s == 0.0);
    const double f = std::sqrt(-2.0 * std::log(s) / s);
    spare_normal_ = v * f;
    has_spare_normal_ = true;
    return u * f;
  }
  double normal(double mean, double stddev) { return mean + stddev * normal(); }

  // Full state, for checkpoints.
  struct State {
    std::array<uint64_t, 4> words;
    bool has_spare_normal;
    double spare_normal;
  };
  State state() const { return {state_, has_spare_normal_, spare_normal_}; }
  void set_state(const State& s) {
    state_ = s.words;
    has_spare_normal_ = s.has_spare_normal;
    spare_normal_ = s.spare_normal;
  }

  // The state as 6 words, for checkpoints: append to `out`, or read from `in` (advancing it).
  void save(std::vector<uint64_t>& out) const {
    out.insert(out.end(), state_.begin(), state_.end());
    out.push_back(has_spare_normal_ ? 1 : 0);
    out.push_back(std::bit_cast<uint64_t>(spare_normal_));
  }
  void load(const uint64_t*& in) {
    for (auto& w : state_) w = *in++;
    has_spare_normal_ = *in++ != 0;
    spare_normal_ = std::bit_cast<double>(*in++);
  }
  static constexpr size_t kSavedWords = 6;

  // Data-parallel training (lib/dist): this process holds rows [begin, begin + count) of every global
  // batch of `rows` rows. A draw for a tensor made of whole local batches (nn::standard_normal: row r of
  // its leading dimension is row r % count of local batch r / count) then draws the global batches and
  // keeps this process's rows, so N processes together see the noise of one process's whole batch.
  // rows = 0 (the default): no shard. Not part of the saved state: the trainer sets it.
  struct BatchShard {
    int64_t rows = 0, begin = 0, count = 0;
  };
  void set_batch_shard(const BatchShard& shard) { shard_ = shard; }
  const BatchShard& batch_shard() const { return shard_; }

 private:
  static uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  std::array<uint64_t, 4> state_{};
  bool has_spare_normal_ = false;
  double spare_normal_ = 0.0;
  BatchShard shard_{};
};

}  // namespace dn
