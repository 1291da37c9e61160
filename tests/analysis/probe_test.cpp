// Ridge probes on synthetic latents: a known linear relation gives R^2 close to 1, independent noise
// close to 0 on held-out rows.
#include <doctest/doctest.h>

#include <cmath>
#include <vector>

#include "analysis/probe.h"
#include "core/error.h"
#include "core/rng.h"

using dn::analysis::ridge_probe;

namespace {

struct Synthetic {
  std::vector<float> features;
  std::vector<double> linear, independent;
};

// rows x 16 Gaussian features; 3 targets that are linear in them (plus 1% noise); 2 targets drawn
// independently.
Synthetic make(int64_t rows, uint64_t seed) {
  dn::Rng rng;
  rng.reseed(seed);
  const int64_t F = 16;
  std::vector<double> w(F * 3);
  for (double& v : w) v = rng.normal();
  Synthetic s;
  for (int64_t i = 0; i < rows; ++i) {
    std::vector<double> f(F);
    for (auto& v : f) v = rng.normal();
    for (double v : f) s.features.push_back(static_cast<float>(v * 3.0 + 1.0));  // not standardised
    for (int j = 0; j < 3; ++j) {
      double y = 5.0 * j;
      for (int64_t k = 0; k < F; ++k) y += w[k * 3 + j] * f[k];
      s.linear.push_back(y + 0.01 * rng.normal());
    }
    for (int j = 0; j < 2; ++j) s.independent.push_back(rng.normal(2.0, 0.5));
  }
  return s;
}

}  // namespace

TEST_CASE("probe: a linear relation is recovered on held-out rows (R^2 close to 1)") {
  const Synthetic s = make(2000, 11);
  const auto r = ridge_probe(s.features.data(), 2000, 16, s.linear.data(), 3);
  CHECK(r.train_rows == 1200);
  CHECK(r.val_rows == 400);
  CHECK(r.test_rows == 400);
  CHECK(r.dims_used == 3);
  REQUIRE(r.r2.size() == 3);
  for (double v : r.r2) CHECK(v > 0.999);
  CHECK(r.r2_mean > 0.999);
  CHECK(r.lambda <= 1e-2);  // little shrinkage is best when the relation is exact
}

TEST_CASE("probe: independent noise is not predicted on held-out rows (R^2 close to 0)") {
  const Synthetic s = make(2000, 12);
  const auto r = ridge_probe(s.features.data(), 2000, 16, s.independent.data(), 2);
  CHECK(r.dims_used == 2);
  CHECK(std::fabs(r.r2_mean) < 0.05);
  for (double v : r.r2) CHECK(v < 0.05);
  // on its own training rows the probe would fit some of the noise; held out it cannot
  std::vector<int32_t> split(2000, 0);
  for (int i = 0; i < 2000; ++i) split[i] = i % 5 == 3 ? 1 : i % 5 == 4 ? 2 : 0;
  const auto r2 = ridge_probe(s.features.data(), 2000, 16, s.independent.data(), 2, split);
  CHECK(r2.test_rows == 400);
  CHECK(std::fabs(r2.r2_mean) < 0.05);
}

TEST_CASE("probe: constant test targets give NaN and are left out of the mean; bad inputs are refused") {
  Synthetic s = make(500, 13);
  std::vector<double> t;
  for (int64_t i = 0; i < 500; ++i) t.insert(t.end(), {s.linear[i * 3], 7.0});
  const auto r = ridge_probe(s.features.data(), 500, 16, t.data(), 2);
  CHECK(r.dims_used == 1);
  CHECK(std::isnan(r.r2[1]));
  CHECK(r.r2_mean > 0.99);
  auto status = [](auto&& f) {
    try {
      f();
    } catch (const dn::Error& e) {
      return e.status();
    }
    return DN_OK;
  };
  std::vector<int32_t> no_test(500, 0);
  no_test[0] = 1;
  CHECK(status([&] { ridge_probe(s.features.data(), 500, 16, t.data(), 2, no_test); }) == DN_EINVAL);
  std::vector<int32_t> short_split(10, 0);
  CHECK(status([&] { ridge_probe(s.features.data(), 500, 16, t.data(), 2, short_split); }) == DN_EINVAL);
  std::vector<double> nan_t = t;
  nan_t[3] = NAN;
  CHECK(status([&] { ridge_probe(s.features.data(), 500, 16, nan_t.data(), 2); }) == DN_EINVAL);
}
