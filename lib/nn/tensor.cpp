#include "nn/tensor.h"

#include <algorithm>

#include "core/error.h"

namespace dn::nn {

Shape::Shape(std::initializer_list<int64_t> dims) : Shape(of(std::span<const int64_t>(dims.begin(), dims.size()))) {}

Shape Shape::of(std::span<const int64_t> dims) {
  if (dims.size() > kMaxRank) fail(DN_EINVAL, "tensor rank " + std::to_string(dims.size()) + " exceeds 5");
  Shape s;
  s.rank_ = static_cast<int>(dims.size());
  for (int i = 0; i < s.rank_; ++i) {
    if (dims[i] < 0) fail(DN_EINVAL, "negative tensor dimension");
    s.dims_[i] = dims[i];
  }
  return s;
}

int64_t Shape::numel() const {
  int64_t n = 1;
  for (int i = 0; i < rank_; ++i) n *= dims_[i];
  return n;
}

int Shape::axis(int a) const {
  const int r = a < 0 ? a + rank_ : a;
  if (r < 0 || r >= rank_) fail(DN_EINVAL, "axis " + std::to_string(a) + " out of range for shape " + str());
  return r;
}

Shape Shape::with(int a, int64_t size) const {
  Shape s = *this;
  s.dims_[axis(a)] = size;
  return s;
}

Shape Shape::inserted(int a, int64_t size) const {
  const int r = a < 0 ? a + rank_ + 1 : a;
  if (r < 0 || r > rank_ || rank_ == kMaxRank) fail(DN_EINVAL, "cannot insert axis into shape " + str());
  Shape s;
  s.rank_ = rank_ + 1;
  for (int i = 0, j = 0; i < s.rank_; ++i) s.dims_[i] = i == r ? size : dims_[j++];
  return s;
}

Shape Shape::removed(int a) const {
  const int r = axis(a);
  Shape s;
  s.rank_ = rank_ - 1;
  for (int i = 0, j = 0; i < rank_; ++i)
    if (i != r) s.dims_[j++] = dims_[i];
  return s;
}

std::string Shape::str() const {
  std::string out = "[";
  for (int i = 0; i < rank_; ++i) out += (i ? ", " : "") + std::to_string(dims_[i]);
  return out + "]";
}

bool Shape::operator==(const Shape& o) const {
  return rank_ == o.rank_ && std::equal(dims_.begin(), dims_.begin() + rank_, o.dims_.begin());
}

Tensor::Tensor(const Shape& shape, float fill) : shape_(shape), data_(static_cast<size_t>(shape.numel()), fill) {}

Tensor::Tensor(const Shape& shape, std::vector<float> values) : shape_(shape), data_(values.begin(), values.end()) {
  if (static_cast<int64_t>(data_.size()) != shape.numel())
    fail(DN_EINVAL, "tensor of shape " + shape.str() + " needs " + std::to_string(shape.numel()) + " values, got " +
                        std::to_string(data_.size()));
}

void Tensor::fill(float v) { std::fill(data_.begin(), data_.end(), v); }

}  // namespace dn::nn
