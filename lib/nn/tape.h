// Reverse-mode autodiff. A forward pass records nodes on a Tape; backward() walks them in reverse and
// accumulates gradients. Values and gradients live in arenas that clear() keeps, so rebuilding the
// graph every iteration does no heap allocation once the arenas have grown.
#pragma once

#include <cstdint>
#include <array>
#include <initializer_list>
#include <span>
#include <string>
#include <unordered_map>
#include <vector>

#include "nn/arena.h"
#include "nn/tensor.h"

namespace dn::nn {

class Tape;

// A trainable tensor. `grad` accumulates over backward() calls until the optimiser zeroes it.
// While `frozen` is set, backward() sends no gradient into it, but still through it to its inputs.
struct Parameter {
  std::string name;  // hierarchical, e.g. "encoder.conv0.weight"
  Tensor value;
  Tensor grad;
  bool frozen = false;
};

// Freezes a group of parameters for the lifetime of the guard (actor loss: transition and reward frozen).
class FreezeGuard {
 public:
  explicit FreezeGuard(std::span<Parameter* const> params);
  ~FreezeGuard();
  FreezeGuard(const FreezeGuard&) = delete;
  FreezeGuard& operator=(const FreezeGuard&) = delete;

 private:
  std::vector<std::pair<Parameter*, bool>> saved_;
};

// Handle of a node on a tape. Cheap to copy; valid until the tape is cleared.
struct Var {
  Tape* tape = nullptr;
  int32_t id = -1;

  bool valid() const { return tape != nullptr; }
  // By value: a reference into the tape would dangle when the next op grows the node list.
  Shape shape() const;
  const float* data() const;
  int64_t numel() const { return shape().numel(); }
  float item() const;  // the value of a one-element tensor
  // Gradient after backward(), or nullptr when no gradient reached this node.
  const float* grad() const;
};

using BackwardFn = void (*)(Tape&, int32_t node);

struct Node {
  Shape shape;
  float* value = nullptr;
  float* grad = nullptr;
  BackwardFn backward = nullptr;  // nullptr for leaves
  Parameter* param = nullptr;     // set on parameter leaves
  int32_t first_input = 0;        // into Tape::edges_
  int32_t input_count = 0;
  bool live = false;              // a gradient path to an unfrozen parameter exists (set by backward)
  // Per-op attributes and saved activations.
  std::array<int64_t, 4> ints{};
  std::array<float, 2> floats{};
  float* saved = nullptr;
  int8_t grad_class = -1;         // with release_grads: size class of the grad buffer (2^class floats)
};

class Tape {
 public:
  Tape();
  Tape(const Tape&) = delete;
  Tape& operator=(const Tape&) = delete;

  // Drop every node; keep the memory.
  void clear();

  Var constant(const Tensor& t);
  Var constant(const Shape& shape, std::span<const float> values);
  // A constant that refers to the caller's values instead of copying them (a batch of frames: 123 MB at
  // the paper's 50 x 50). They must stay alive and unchanged while the tape uses the node (until clear()
  // or the next backward() that no longer reaches it); the tape never writes them.
  Var external(const Shape& shape, std::span<const float> values);
  Var full(const Shape& shape, float value);
  Var param(Parameter& p);
  // Same values, no gradient path (stop-gradient).
  Var detach(Var x);

  // Accumulate d(loss)/d(parameter) into every unfrozen parameter's grad. May be called more than once on
  // the same tape (retain_graph): node gradients are recomputed from scratch each time.
  void backward(Var loss);

  size_t node_count() const { return nodes_.size(); }

  // Memory policy of backward(). With release on, the gradient buffer of an intermediate node is recycled
  // for later nodes as soon as the node's own backward step has run, which lowers peak memory (PyTorch
  // frees them too); Var::grad() of intermediate nodes is then nullptr after backward(). Parameters'
  // gradients are never affected. Values are identical either way. Off by default.
  void set_release_grads(bool on) { release_grads_ = on; }
  bool release_grads() const { return release_grads_; }

  // --- for op implementations ---
  Node& node(int32_t id) { return nodes_[id]; }
  const Node& node(int32_t id) const { return nodes_[id]; }
  int32_t input(const Node& n, int i) const { return edges_[n.first_input + i]; }
  // Record an op node with an uninitialised value buffer of `shape`.
  Var record(const Shape& shape, BackwardFn backward, std::span<const Var> inputs);
  Var record(const Shape& shape, BackwardFn backward, std::initializer_list<Var> inputs) {
    return record(shape, backward, std::span<const Var>(inputs.begin(), inputs.size()));
  }
  // A node sharing `x`'s values under another shape (reshape, detach).
  Var view(Var x, const Shape& shape, BackwardFn backward);
  float* alloc(int64_t count) { return values_.alloc(count); }
  // Gradient buffer of node `id` during backward, zero-initialised on first use; nullptr if not live.
  // With `fresh` (for an op that writes all of the gradient in one pass): a buffer this call creates for
  // a non-parameter node is left uninitialised and *fresh is set; the op must then overwrite every
  // element (GEMM beta 0, `=`) instead of adding. Saves a memset of the biggest buffers (perf: memset
  // was 6-7% of the paper-size updates). *fresh is false when the buffer already holds gradient.
  float* grad_of(int32_t id, bool* fresh = nullptr);
  // Scratch that lives until the next backward() or clear(): zeroed, or uninitialised for a caller that
  // writes all of it.
  float* scratch(int64_t count, bool zeroed = true) { return zeroed ? grads_.alloc_zeroed(count) : grads_.alloc(count); }

 private:
  // Appends a node whose value is `value` (arena memory or a parameter's storage).
  Var push(const Shape& shape, BackwardFn backward, std::span<const Var> inputs, float* value);

  std::vector<Node> nodes_;
  std::vector<int32_t> edges_;
  Arena values_;
  Arena grads_;
  // The node that already holds each parameter on this tape: one leaf per parameter, and tapes of
  // different threads never write into shared parameters (an agent is shared by many threads).
  std::unordered_map<const Parameter*, int32_t> param_nodes_;
  // Released gradient buffers (arena memory) by size class: class k holds 2^k floats. The vectors keep
  // their capacity, so the steady state allocates nothing.
  std::array<std::vector<float*>, 48> free_grads_;
  bool release_grads_ = false;
};

// Throws DN_EINVAL unless `v` is a valid node of `tape`.
void check_same_tape(Var a, Var b, const char* op);

}  // namespace dn::nn
