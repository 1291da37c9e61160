#include "analysis/probe.h"

#include <Eigen/Dense>
#include <cmath>
#include <limits>
#include <string>

#include "core/error.h"

namespace dn::analysis {
namespace {

using Matrix = Eigen::MatrixXd;
using Vector = Eigen::VectorXd;

struct Data {
  Matrix x, y;
};

// Rows of (features, targets) whose split is in `which`.
Data gather(const Eigen::Ref<const Matrix>& x, const Eigen::Ref<const Matrix>& y, const std::vector<int32_t>& split,
            int32_t a, int32_t b) {
  int64_t n = 0;
  for (int32_t s : split) n += (s == a || s == b);
  Data d{Matrix(n, x.cols()), Matrix(n, y.cols())};
  int64_t r = 0;
  for (int64_t i = 0; i < static_cast<int64_t>(split.size()); ++i)
    if (split[i] == a || split[i] == b) {
      d.x.row(r) = x.row(i);
      d.y.row(r) = y.row(i);
      ++r;
    }
  return d;
}

struct Fit {
  Vector x_mean, x_scale, y_mean;
  Matrix w;
  Matrix predict(const Matrix& x) const {
    Matrix z = (x.rowwise() - x_mean.transpose()).array().rowwise() / x_scale.transpose().array();
    return (z * w).rowwise() + y_mean.transpose();
  }
};

Fit fit(const Data& d, double lambda) {
  Fit f;
  const double n = static_cast<double>(d.x.rows());
  f.x_mean = d.x.colwise().mean().transpose();
  f.y_mean = d.y.colwise().mean().transpose();
  Matrix z = d.x.rowwise() - f.x_mean.transpose();
  f.x_scale = (z.array().square().colwise().sum() / n).sqrt().transpose();
  for (Eigen::Index j = 0; j < f.x_scale.size(); ++j)
    if (!(f.x_scale[j] > 1e-12)) f.x_scale[j] = 1.0;  // a constant feature stays zero
  z = z.array().rowwise() / f.x_scale.transpose().array();
  const Matrix yc = d.y.rowwise() - f.y_mean.transpose();
  Matrix gram = z.transpose() * z;
  gram.diagonal().array() += lambda * n;
  f.w = gram.ldlt().solve(z.transpose() * yc);
  return f;
}

// R^2 per target column; NaN where the column is constant.
std::vector<double> r2_per_dim(const Matrix& y, const Matrix& pred) {
  std::vector<double> r2(static_cast<size_t>(y.cols()));
  for (Eigen::Index j = 0; j < y.cols(); ++j) {
    const double mean = y.col(j).mean();
    const double sst = (y.col(j).array() - mean).square().sum();
    const double sse = (y.col(j) - pred.col(j)).squaredNorm();
    const double scale = std::max(1.0, y.col(j).cwiseAbs().maxCoeff());
    r2[j] = sst > 1e-12 * scale * scale * y.rows() ? 1.0 - sse / sst : std::numeric_limits<double>::quiet_NaN();
  }
  return r2;
}

double mean_finite(const std::vector<double>& v, int64_t* used = nullptr) {
  double sum = 0;
  int64_t n = 0;
  for (double x : v)
    if (std::isfinite(x)) sum += x, ++n;
  if (used) *used = n;
  return n ? sum / n : std::numeric_limits<double>::quiet_NaN();
}

}  // namespace

ProbeResult ridge_probe(const float* features, int64_t rows, int64_t feature_dim, const double* targets,
                        int64_t target_dim, std::span<const int32_t> split_in, std::span<const double> lambdas_in) {
  if (!features || !targets) fail(DN_EINVAL, "probe: features or targets is NULL");
  if (rows < 3 || feature_dim < 1 || target_dim < 1) fail(DN_EINVAL, "probe: need >= 3 rows and non-empty dims");
  if (!split_in.empty() && static_cast<int64_t>(split_in.size()) != rows)
    fail(DN_EINVAL, "probe: split has " + std::to_string(split_in.size()) + " entries, rows is " + std::to_string(rows));
  std::vector<int32_t> split(split_in.begin(), split_in.end());
  if (split.empty()) {
    split.resize(static_cast<size_t>(rows));
    for (int64_t i = 0; i < rows; ++i) split[i] = i < rows * 6 / 10 ? 0 : i < rows * 8 / 10 ? 1 : 2;
  }
  for (int32_t s : split)
    if (s < 0 || s > 2) fail(DN_EINVAL, "probe: split entries must be 0 (train), 1 (validation) or 2 (test)");
  std::vector<double> lambdas(lambdas_in.begin(), lambdas_in.end());
  if (lambdas.empty())
    for (double l = 1e-6; l < 1.5e2; l *= 10) lambdas.push_back(l);
  for (double l : lambdas)
    if (!(l >= 0) || !std::isfinite(l)) fail(DN_EINVAL, "probe: lambdas must be finite and >= 0");

  const Matrix x = Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
                       features, rows, feature_dim).cast<double>();
  const Matrix y = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      targets, rows, target_dim);
  if (!x.allFinite() || !y.allFinite()) fail(DN_EINVAL, "probe: features or targets contain NaN or infinity");
  const Data train = gather(x, y, split, 0, 0), val = gather(x, y, split, 1, 1), test = gather(x, y, split, 2, 2);
  if (train.x.rows() < 2 || val.x.rows() < 1 || test.x.rows() < 2)
    fail(DN_EINVAL, "probe: need >= 2 train, >= 1 validation and >= 2 test rows");

  ProbeResult result;
  result.train_rows = train.x.rows();
  result.val_rows = val.x.rows();
  result.test_rows = test.x.rows();
  double best = -std::numeric_limits<double>::infinity();
  result.lambda = lambdas.front();
  for (double l : lambdas) {
    const Fit f = fit(train, l);
    // validation score: SSE relative to the validation variance, summed over dims (robust to constant dims)
    const Matrix pred = f.predict(val.x);
    double score = 0;
    for (Eigen::Index j = 0; j < y.cols(); ++j) {
      const double sst = (val.y.col(j).array() - val.y.col(j).mean()).square().sum() + 1e-12;
      score -= (val.y.col(j) - pred.col(j)).squaredNorm() / sst;
    }
    if (score > best) best = score, result.lambda = l;
  }
  const Fit f = fit(gather(x, y, split, 0, 1), result.lambda);
  result.r2 = r2_per_dim(test.y, f.predict(test.x));
  result.r2_mean = mean_finite(result.r2, &result.dims_used);
  return result;
}

}  // namespace dn::analysis
