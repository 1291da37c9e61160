#include "nn/arena.h"

#include <algorithm>
#include <cstring>
#include <new>

namespace dn::nn {

namespace {
constexpr int64_t kAlignFloats = 16;
constexpr int64_t kMinBlockFloats = int64_t{1} << 20;
}  // namespace

Arena::Block Arena::make_block(int64_t capacity) {
  void* p = std::aligned_alloc(64, static_cast<size_t>(capacity) * sizeof(float));
  if (!p) throw std::bad_alloc();
  return Block{std::unique_ptr<float, Free>(static_cast<float*>(p)), capacity};
}

float* Arena::alloc(int64_t count) {
  const int64_t n = std::max<int64_t>(kAlignFloats, (count + kAlignFloats - 1) / kAlignFloats * kAlignFloats);
  while (current_ < blocks_.size() && used_ + n > blocks_[current_].capacity) {
    ++current_;
    used_ = 0;
  }
  if (current_ == blocks_.size()) {
    const int64_t last = blocks_.empty() ? 0 : blocks_.back().capacity;
    blocks_.push_back(make_block(std::max({n, 2 * last, kMinBlockFloats})));
    used_ = 0;
  }
  float* p = blocks_[current_].data.get() + used_;
  used_ += n;
  return p;
}

float* Arena::alloc_zeroed(int64_t count) {
  float* p = alloc(count);
  std::memset(p, 0, static_cast<size_t>(count) * sizeof(float));
  return p;
}

void Arena::reset() {
  if (blocks_.size() > 1) {
    const int64_t total = capacity();
    blocks_.clear();
    blocks_.push_back(make_block(total));
  }
  current_ = 0;
  used_ = 0;
}

int64_t Arena::capacity() const {
  int64_t total = 0;
  for (const auto& b : blocks_) total += b.capacity;
  return total;
}

}  // namespace dn::nn
