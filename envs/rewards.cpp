#include "envs/rewards.h"

#include <cmath>
#include <numbers>
#include <string>

#include "core/error.h"

namespace dn::envs {
namespace {

bool strictly_inside_unit(Sigmoid s) {
  return s == Sigmoid::Gaussian || s == Sigmoid::Hyperbolic || s == Sigmoid::LongTail ||
         s == Sigmoid::Reciprocal || s == Sigmoid::TanhSquared;
}

// S(d) with S(0) = 1 and S(1) = v, for d >= 0.
double sigmoid_value(double d, double v, Sigmoid s) {
  switch (s) {
    case Sigmoid::Gaussian: {
      const double scale = std::sqrt(-2.0 * std::log(v));
      return std::exp(-0.5 * (d * scale) * (d * scale));
    }
    case Sigmoid::Hyperbolic: return 1.0 / std::cosh(d * std::acosh(1.0 / v));
    case Sigmoid::LongTail: {
      const double scale = std::sqrt(1.0 / v - 1.0);
      return 1.0 / ((d * scale) * (d * scale) + 1.0);
    }
    case Sigmoid::Reciprocal: return 1.0 / (std::abs(d) * (1.0 / v - 1.0) + 1.0);
    case Sigmoid::Cosine: {
      const double ds = d * std::acos(2.0 * v - 1.0) / std::numbers::pi;
      return std::abs(ds) < 1.0 ? (1.0 + std::cos(std::numbers::pi * ds)) / 2.0 : 0.0;
    }
    case Sigmoid::Linear: {
      const double ds = d * (1.0 - v);
      return std::abs(ds) < 1.0 ? 1.0 - ds : 0.0;
    }
    case Sigmoid::Quadratic: {
      const double ds = d * std::sqrt(1.0 - v);
      return std::abs(ds) < 1.0 ? 1.0 - ds * ds : 0.0;
    }
    case Sigmoid::TanhSquared: {
      const double t = std::tanh(d * std::atanh(std::sqrt(1.0 - v)));
      return 1.0 - t * t;
    }
  }
  return 0.0;
}

}  // namespace

double tolerance(double x, double lo, double hi, double margin, Sigmoid sigmoid, double value_at_margin) {
  if (lo > hi) fail(DN_EINVAL, "tolerance: lower bound " + std::to_string(lo) + " > upper bound " + std::to_string(hi));
  if (margin < 0) fail(DN_EINVAL, "tolerance: margin must be >= 0");
  const bool in_bounds = lo <= x && x <= hi;
  if (margin == 0) return in_bounds ? 1.0 : 0.0;
  const double v = value_at_margin;
  if (strictly_inside_unit(sigmoid) ? !(v > 0 && v < 1) : !(v >= 0 && v < 1))
    fail(DN_EINVAL, "tolerance: value_at_margin " + std::to_string(v) + " is outside the sigmoid's range");
  if (in_bounds) return 1.0;
  const double d = (x < lo ? lo - x : x - hi) / margin;
  return sigmoid_value(d, v, sigmoid);
}

}  // namespace dn::envs
