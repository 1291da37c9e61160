#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "envs/reacher/reacher.h"
#include "envs/rewards.h"

using namespace dn::envs;

TEST_CASE("tolerance: hard bounds without margin") {
  CHECK(tolerance(0.5, 0, 1) == 1.0);
  CHECK(tolerance(0.0, 0, 1) == 1.0);
  CHECK(tolerance(1.0, 0, 1) == 1.0);
  CHECK(tolerance(1.0000001, 0, 1) == 0.0);
  CHECK(tolerance(-0.1, 0, 1) == 0.0);
}

TEST_CASE("tolerance: every sigmoid is 1 at the bound and value_at_margin one margin out") {
  for (Sigmoid s : {Sigmoid::Gaussian, Sigmoid::Hyperbolic, Sigmoid::LongTail, Sigmoid::Reciprocal, Sigmoid::Cosine,
                    Sigmoid::Linear, Sigmoid::Quadratic, Sigmoid::TanhSquared}) {
    CAPTURE(static_cast<int>(s));
    CHECK(tolerance(2.0, 0, 2, 0.5, s, 0.3) == 1.0);
    CHECK(tolerance(2.5, 0, 2, 0.5, s, 0.3) == doctest::Approx(0.3).epsilon(1e-12));
    CHECK(tolerance(-0.5, 0, 2, 0.5, s, 0.3) == doctest::Approx(0.3).epsilon(1e-12));
    // Monotone decreasing away from the bounds.
    CHECK(tolerance(2.2, 0, 2, 0.5, s, 0.3) > tolerance(2.4, 0, 2, 0.5, s, 0.3));
  }
}

TEST_CASE("tolerance: closed forms used by the DMC tasks") {
  // Walker standing: 0.1 ** (((1.2 - h)/0.6) ** 2) below 1.2.
  for (double h : {0.0, 0.3, 0.9, 1.19}) {
    CAPTURE(h);
    CHECK(tolerance(h, 1.2, INFINITY, 0.6) == doctest::Approx(std::pow(0.1, std::pow((1.2 - h) / 0.6, 2))).epsilon(1e-12));
  }
  // Cheetah: linear with value 0 at the margin equals clip(v/10, 0, 1).
  for (double v : {-3.0, 0.0, 2.5, 7.0, 10.0, 15.0}) {
    CAPTURE(v);
    CHECK(tolerance(v, 10, INFINITY, 10, Sigmoid::Linear, 0.0) == doctest::Approx(std::clamp(v / 10, 0.0, 1.0)));
  }
  // Gaussian exact value: exp(-0.5 * (d * sqrt(-2 ln 0.1))^2) at d = 0.5 is 0.1^0.25.
  CHECK(tolerance(1.5, 0, 1, 1, Sigmoid::Gaussian, 0.1) == doctest::Approx(std::pow(0.1, 0.25)).epsilon(1e-12));
}

TEST_CASE("tolerance: invalid arguments are errors") {
  CHECK_THROWS_AS(tolerance(0, 1, 0), dn::Error);
  CHECK_THROWS_AS(tolerance(0, 0, 1, -1), dn::Error);
  CHECK_THROWS_AS(tolerance(2, 0, 1, 1, Sigmoid::Gaussian, 0.0), dn::Error);
  CHECK_THROWS_AS(tolerance(2, 0, 1, 1, Sigmoid::Linear, 1.0), dn::Error);
  CHECK(tolerance(2, 0, 1, 1, Sigmoid::Linear, 0.0) == 0.0);
}

TEST_CASE("reacher reward: 1 within target radius + finger radius (0.06 m), else 0") {
  CHECK(reacher_reward(0.0, 0.05, 0.01) == 1.0);
  CHECK(reacher_reward(0.0599, 0.05, 0.01) == 1.0);
  CHECK(reacher_reward(0.06, 0.05, 0.01) == 1.0);
  CHECK(reacher_reward(0.0601, 0.05, 0.01) == 0.0);
  CHECK(reacher_reward(0.3, 0.05, 0.01) == 0.0);
}
