#include "envs/distractors/camera_jitter.h"

#include <bit>
#include <cmath>
#include <opencv2/imgproc.hpp>

namespace dn::envs {

namespace {

template <int D>
double norm(const std::array<double, D>& p) {
  if constexpr (D == 2) return std::hypot(p[0], p[1]);
  else if constexpr (D == 3) return std::hypot(p[0], p[1], p[2]);
  double sum = 0;
  for (double x : p) sum += x * x;
  return std::sqrt(sum);
}

}  // namespace

template <int D>
void SmoothRandomWalkN<D>::reset() {
  const double p_std = config_.pull_radius / std::sqrt(static_cast<double>(D));
  for (auto& x : p_) x = rng_.normal() * p_std;
  for (auto& x : v_) x = rng_.normal() * config_.accel_std;
}

template <int D>
void SmoothRandomWalkN<D>::step() {
  const double n = norm<D>(p_);
  Vec a;
  for (auto& x : a) x = rng_.normal() * config_.accel_std;  // drawn every step, as the original does
  if (n >= config_.pull_radius)
    for (int i = 0; i < D; ++i) a[i] = -config_.pull * p_[i];
  const double decay = std::pow(config_.velocity_decay, config_.time_scale);
  for (int i = 0; i < D; ++i) {
    v_[i] = (v_[i] + config_.time_scale * a[i]) * decay;
    p_[i] += config_.time_scale * v_[i];
  }
}

template <int D>
void SmoothRandomWalkN<D>::save(std::vector<uint64_t>& out) const {
  rng_.save(out);
  for (double x : p_) out.push_back(std::bit_cast<uint64_t>(x));
  for (double x : v_) out.push_back(std::bit_cast<uint64_t>(x));
}

template <int D>
void SmoothRandomWalkN<D>::load(const uint64_t*& in) {
  rng_.load(in);
  for (double& x : p_) x = std::bit_cast<double>(*in++);
  for (double& x : v_) x = std::bit_cast<double>(*in++);
}

template class SmoothRandomWalkN<2>;
template class SmoothRandomWalkN<3>;

void translate_frame(uint8_t* rgb, int width, int height, double dx, double dy) {
  cv::Mat frame(height, width, CV_8UC3, rgb);
  const cv::Mat shift = (cv::Mat_<double>(2, 3) << 1, 0, dx, 0, 1, dy);
  cv::Mat moved;
  cv::warpAffine(frame, moved, shift, frame.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT, cv::Scalar(0, 0, 0));
  moved.copyTo(frame);
}

void CameraJitter::apply(uint8_t* rgb, int width, int height) {
  const auto d = walk_.offset_pixels();
  translate_frame(rgb, width, height, d[0], d[1]);
}

void CameraJitter::noise_state(double* out) const {
  const auto d = walk_.offset_pixels();
  out[0] = d[0];
  out[1] = d[1];
}

}  // namespace dn::envs
