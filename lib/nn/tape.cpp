#include "nn/tape.h"

#include <algorithm>
#include <cstring>

#include "core/error.h"

namespace dn::nn {

FreezeGuard::FreezeGuard(std::span<Parameter* const> params) {
  saved_.reserve(params.size());
  for (Parameter* p : params) {
    saved_.emplace_back(p, p->frozen);
    p->frozen = true;
  }
}

FreezeGuard::~FreezeGuard() {
  for (auto& [p, was] : saved_) p->frozen = was;
}

Shape Var::shape() const { return tape->node(id).shape; }
const float* Var::data() const { return tape->node(id).value; }
const float* Var::grad() const { return tape->node(id).grad; }

float Var::item() const {
  if (numel() != 1) fail(DN_EINVAL, "item() of a tensor of shape " + shape().str());
  return data()[0];
}

void check_same_tape(Var a, Var b, const char* op) {
  if (!a.valid() || !b.valid() || a.tape != b.tape)
    fail(DN_EINVAL, std::string(op) + ": operands must be valid nodes of the same tape");
}

Tape::Tape() = default;

void Tape::clear() {
  nodes_.clear();
  edges_.clear();
  values_.reset();
  grads_.reset();
  for (auto& list : free_grads_) list.clear();
  param_nodes_.clear();
}

Var Tape::record(const Shape& shape, BackwardFn backward, std::span<const Var> inputs) {
  return push(shape, backward, inputs, values_.alloc(shape.numel()));
}

Var Tape::push(const Shape& shape, BackwardFn backward, std::span<const Var> inputs, float* value) {
  Node n;
  n.shape = shape;
  n.value = value;
  n.backward = backward;
  n.first_input = static_cast<int32_t>(edges_.size());
  n.input_count = static_cast<int32_t>(inputs.size());
  for (const Var& v : inputs) {
    if (v.tape != this) fail(DN_EINVAL, "an op input belongs to another tape or is invalid");
    edges_.push_back(v.id);
  }
  nodes_.push_back(n);
  return Var{this, static_cast<int32_t>(nodes_.size() - 1)};
}

Var Tape::view(Var x, const Shape& shape, BackwardFn backward) {
  if (shape.numel() != x.numel()) fail(DN_EINVAL, "cannot view " + x.shape().str() + " as " + shape.str());
  const Var inputs[] = {x};
  return push(shape, backward, inputs, nodes_[x.id].value);
}

Var Tape::constant(const Shape& shape, std::span<const float> values) {
  if (static_cast<int64_t>(values.size()) != shape.numel())
    fail(DN_EINVAL, "constant of shape " + shape.str() + " given " + std::to_string(values.size()) + " values");
  const Var v = record(shape, nullptr, {});
  std::memcpy(nodes_[v.id].value, values.data(), values.size() * sizeof(float));
  return v;
}

Var Tape::external(const Shape& shape, std::span<const float> values) {
  if (static_cast<int64_t>(values.size()) != shape.numel())
    fail(DN_EINVAL, "external of shape " + shape.str() + " given " + std::to_string(values.size()) + " values");
  // No backward and never live: nothing writes through the pointer (node values are mutable only for
  // parameters and op outputs).
  return push(shape, nullptr, {}, const_cast<float*>(values.data()));
}

Var Tape::constant(const Tensor& t) { return constant(t.shape(), t.span()); }

Var Tape::full(const Shape& shape, float value) {
  const Var v = record(shape, nullptr, {});
  std::fill_n(nodes_[v.id].value, shape.numel(), value);
  return v;
}

Var Tape::param(Parameter& p) {
  const auto [it, inserted] = param_nodes_.try_emplace(&p, -1);
  // A cached node is reused only if it still describes p (a destroyed parameter's address may be reused).
  if (!inserted && nodes_[it->second].value == p.value.data() && nodes_[it->second].shape == p.value.shape())
    return Var{this, it->second};
  const Var v = push(p.value.shape(), nullptr, {}, p.value.data());
  nodes_[v.id].param = &p;
  it->second = v.id;
  return v;
}

Var Tape::detach(Var x) { return view(x, x.shape(), nullptr); }

float* Tape::grad_of(int32_t id, bool* fresh) {
  if (fresh) *fresh = false;
  Node& n = nodes_[id];
  if (!n.live) return nullptr;
  if (!n.grad) {
    if (n.param) {
      Parameter& p = *n.param;
      if (!(p.grad.shape() == p.value.shape())) p.grad = Tensor(p.value.shape());
      n.grad = p.grad.data();
    } else {
      const int64_t count = n.shape.numel();
      if (!release_grads_) {
        n.grad = fresh ? grads_.alloc(count) : grads_.alloc_zeroed(count);
      } else {
        // buffers of 2^k floats: a released one of the same class fits (the pages beyond `count` stay
        // untouched, so rounding up costs address space, not resident memory)
        int k = 4;
        while ((int64_t{1} << k) < count) ++k;
        n.grad_class = static_cast<int8_t>(k);
        auto& list = free_grads_[static_cast<size_t>(k)];
        if (!list.empty()) {
          n.grad = list.back();
          list.pop_back();
        } else {
          n.grad = grads_.alloc(int64_t{1} << k);
        }
        if (!fresh) std::memset(n.grad, 0, static_cast<size_t>(count) * sizeof(float));
      }
      if (fresh) *fresh = true;
    }
  }
  return n.grad;
}

void Tape::backward(Var loss) {
  if (loss.tape != this) fail(DN_EINVAL, "backward: the loss belongs to another tape");
  if (loss.numel() != 1) fail(DN_EINVAL, "backward: the loss must have one element, got " + loss.shape().str());
  grads_.reset();
  for (auto& list : free_grads_) list.clear();
  // Forward sweep: which nodes lead to an unfrozen parameter.
  for (int32_t i = 0; i <= loss.id; ++i) {
    Node& n = nodes_[i];
    n.grad = nullptr;
    n.live = n.param ? !n.param->frozen : false;
    if (n.backward)
      for (int k = 0; k < n.input_count && !n.live; ++k) n.live = nodes_[input(n, k)].live;
  }
  for (size_t i = loss.id + 1; i < nodes_.size(); ++i) {
    nodes_[i].grad = nullptr;
    nodes_[i].live = false;
  }
  float* seed = grad_of(loss.id);
  if (!seed) return;
  seed[0] += 1.0f;
  for (int32_t i = loss.id; i >= 0; --i) {
    if (!nodes_[i].backward || !nodes_[i].grad) continue;
    nodes_[i].backward(*this, i);
    // every consumer of node i has a higher id and has run: its gradient is complete and now unused
    Node& n = nodes_[i];
    if (release_grads_ && !n.param && n.grad_class >= 0) {
      free_grads_[static_cast<size_t>(n.grad_class)].push_back(n.grad);
      n.grad = nullptr;
    }
  }
}

}  // namespace dn::nn
