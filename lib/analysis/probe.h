// Linear (ridge) probes: how much of a target (the true agent state, the noise state) a latent
// representation holds, as held-out R^2.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

namespace dn::analysis {

struct ProbeResult {
  double r2_mean = 0;      // mean of r2 over the dims with variance in the test split
  std::vector<double> r2;  // per target dim on the test split; NaN where the test values are constant
  double lambda = 0;       // the ridge strength chosen on the validation split (on standardised features)
  int64_t train_rows = 0, val_rows = 0, test_rows = 0, dims_used = 0;
};

// Fit targets [rows, target_dim] from features [rows, feature_dim] (both row-major). split[i] is 0
// (train), 1 (validation) or 2 (test); empty = the rows in order, 60% / 20% / 20%. Features are
// standardised and targets centred on the training rows; for each lambda (relative to the training row
// count; empty = 1e-6 ... 1e2 by decades) the ridge solution on train is scored by mean R^2 on
// validation, the best lambda is refitted on train + validation and R^2 = 1 - SSE / SST is reported on
// the test rows (SST around the test mean). Throws DN_EINVAL for bad sizes or an empty split.
ProbeResult ridge_probe(const float* features, int64_t rows, int64_t feature_dim, const double* targets,
                        int64_t target_dim, std::span<const int32_t> split = {}, std::span<const double> lambdas = {});

}  // namespace dn::analysis
