// Tape semantics: backward, detach, frozen parameters, retained graphs, arena reuse, recurrent unrolls.
#include <cstring>

#include "gradcheck.h"
#include "nn/modules.h"

using namespace dn;
using namespace dn::nn;
using dn::nn::test::check_gradients;
using dn::nn::test::random_param;

TEST_CASE("backward of a small graph gives the hand-computed gradient") {
  Parameter a{"a", Tensor(Shape{2}, {1.0f, 2.0f}), Tensor(Shape{2})};
  Parameter b{"b", Tensor(Shape{2}, {3.0f, -1.0f}), Tensor(Shape{2})};
  Tape t;
  const Var l = sum(t.param(a) * t.param(b) + square(t.param(a)));  // dl/da = b + 2a, dl/db = a
  CHECK(l.item() == 6.0f);
  t.backward(l);
  CHECK(a.grad[0] == 5.0f);
  CHECK(a.grad[1] == 3.0f);
  CHECK(b.grad[0] == 1.0f);
  CHECK(b.grad[1] == 2.0f);
  // A second backward on the same graph (retain_graph) accumulates again, like PyTorch.
  t.backward(l);
  CHECK(a.grad[0] == 10.0f);
  CHECK_THROWS_AS(t.backward(t.param(a)), dn::Error);  // not a scalar
}

TEST_CASE("detach stops the gradient; frozen parameters pass it through") {
  Parameter w{"w", Tensor(Shape{1}, {3.0f}), Tensor(Shape{1})};
  Parameter x{"x", Tensor(Shape{1}, {2.0f}), Tensor(Shape{1})};
  Tape t;
  const Var y = t.param(w) * t.param(x);
  const Var l = sum(y * t.detach(y));  // d/dw = x * y (only the first factor)
  t.backward(l);
  CHECK(w.grad[0] == 12.0f);
  CHECK(x.grad[0] == 18.0f);

  w.grad.fill(0.0f);
  x.grad.fill(0.0f);
  {
    Parameter* frozen[] = {&w};
    const FreezeGuard guard(frozen);
    t.backward(sum(square(y)));  // d/dx = 2 y w = 36; w frozen
  }
  CHECK(w.grad[0] == 0.0f);
  CHECK(x.grad[0] == 36.0f);
  CHECK_FALSE(w.frozen);
}

TEST_CASE("a cleared tape reuses its memory") {
  Rng rng(1);
  auto w = random_param(Shape{64, 64}, rng);
  Tape t;
  const auto run = [&] {
    t.clear();
    Var h = t.full(Shape{8, 64}, 0.5f);
    for (int i = 0; i < 10; ++i) h = tanh(linear(h, t.param(*w), Var{}));
    t.backward(sum(h));
    return h.data();
  };
  run();
  const float* first = run();
  const float* second = run();
  CHECK(first == second);  // same arena addresses: nothing was reallocated
}

TEST_CASE("three-step unrolled recurrent graph") {
  Rng rng(2);
  auto w = random_param(Shape{4, 4}, rng, -0.8, 0.8, "w");
  auto u = random_param(Shape{4, 3}, rng, -0.8, 0.8, "u");
  auto h0 = random_param(Shape{2, 4}, rng, -1, 1, "h0");
  auto xs = random_param(Shape{3, 2, 3}, rng, -1, 1, "xs");
  check_gradients({w.get(), u.get(), h0.get(), xs.get()}, [&](Tape& t) {
    Var h = t.param(*h0);
    std::vector<Var> outs;
    for (int step = 0; step < 3; ++step) {
      h = tanh(linear(h, t.param(*w), Var{}) + linear(select(t.param(*xs), 0, step), t.param(*u), Var{}));
      outs.push_back(h);
    }
    return stack(outs, 0);
  });
}

TEST_CASE("release_grads recycles intermediate gradient buffers and gives identical parameter gradients") {
  Rng rng(21);
  const Linear a(12, 32, rng), b(32, 32, rng);
  const Tensor x = test::random_tensor(Shape{40, 12}, rng);
  const auto run = [&](bool release, const float** hidden_grad) {
    std::vector<Parameter*> params = a.parameters();
    for (Parameter* p : b.parameters()) params.push_back(p);
    for (Parameter* p : params) p->grad.fill(0.0f);
    Tape t;
    t.set_release_grads(release);
    Var h = tanh(a(t.constant(x)));
    const Var first = h;
    for (int step = 0; step < 4; ++step) h = tanh(b(h)) + h;  // same shapes every step: buffers get reused
    const Var loss = mean(square(h));
    t.backward(loss);
    t.backward(loss);  // twice on one graph, as retain_graph
    *hidden_grad = first.grad();
    std::vector<float> bytes;
    for (Parameter* p : params) bytes.insert(bytes.end(), p->grad.span().begin(), p->grad.span().end());
    return bytes;
  };
  const float* kept = nullptr;
  const float* released = reinterpret_cast<const float*>(1);
  const auto off = run(false, &kept), on = run(true, &released);
  REQUIRE(off.size() == on.size());
  CHECK(std::memcmp(off.data(), on.data(), off.size() * sizeof(float)) == 0);
  CHECK(kept != nullptr);
  CHECK(released == nullptr);
}

TEST_CASE("external constants refer to the caller's values, are never written, and carry gradients past them") {
  std::vector<float> target{1.0f, -2.0f, 0.5f};
  const std::vector<float> copy = target;
  Parameter a{"a", Tensor(Shape{3}, {0.0f, 1.0f, 2.0f}), Tensor(Shape{3})};
  Tape t;
  const Var e = t.external(Shape{3}, target);
  CHECK(e.data() == target.data());  // no copy
  const Var l = squared_distance(t.param(a), e);  // sum (a - target)^2
  CHECK(l.item() == doctest::Approx(1.0 + 9.0 + 2.25));
  t.backward(l);
  CHECK(a.grad[0] == doctest::Approx(-2.0));  // 2 (a - target)
  CHECK(a.grad[1] == doctest::Approx(6.0));
  CHECK(a.grad[2] == doctest::Approx(3.0));
  CHECK(target == copy);
  CHECK_THROWS_AS(t.external(Shape{4}, target), dn::Error);  // the size must match the shape
}
