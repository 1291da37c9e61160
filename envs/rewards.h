// dm_control's rewards.tolerance (dm_control/utils/rewards.py), exactly: 1 inside [lo, hi], else a
// sigmoid of the distance to the bounds in units of `margin`, equal to value_at_margin at one margin.
#pragma once

namespace dn::envs {

enum class Sigmoid { Gaussian, Hyperbolic, LongTail, Reciprocal, Cosine, Linear, Quadratic, TanhSquared };

// Throws dn::Error(DN_EINVAL) for lo > hi, margin < 0 or a value_at_margin outside the sigmoid's range.
double tolerance(double x, double lo, double hi, double margin = 0.0, Sigmoid sigmoid = Sigmoid::Gaussian,
                 double value_at_margin = 0.1);

}  // namespace dn::envs
