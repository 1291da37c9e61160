// Bump allocator for tape values and gradients: reset() keeps the memory, so a training loop that
// rebuilds the same graph every iteration allocates nothing after the first one.
#pragma once

#include <cstdint>
#include <cstdlib>
#include <memory>
#include <vector>

namespace dn::nn {

class Arena {
 public:
  // 64-byte aligned (one AVX-512 vector), uninitialised.
  float* alloc(int64_t count);
  float* alloc_zeroed(int64_t count);
  // Forget all allocations. Blocks are merged into one, so the steady state is a single block.
  void reset();
  int64_t capacity() const;

 private:
  struct Free {
    void operator()(float* p) const { std::free(p); }
  };
  struct Block {
    std::unique_ptr<float, Free> data;
    int64_t capacity = 0;
  };
  static Block make_block(int64_t capacity);

  std::vector<Block> blocks_;
  size_t current_ = 0;
  int64_t used_ = 0;
};

}  // namespace dn::nn
