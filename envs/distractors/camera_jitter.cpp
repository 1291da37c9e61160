#include "envs/distractors/camera_jitter.h"

#include <bit>
#include <cmath>
#include <opencv2/imgproc.hpp>

namespace dn::envs {

void SmoothRandomWalk::reset() {
  const double p_std = config_.pull_radius / std::sqrt(2.0);
  for (auto& x : p_) x = rng_.normal() * p_std;
  for (auto& x : v_) x = rng_.normal() * config_.accel_std;
}

void SmoothRandomWalk::step() {
  const double norm = std::hypot(p_[0], p_[1]);
  std::array<double, 2> a;
  for (auto& x : a) x = rng_.normal() * config_.accel_std;  // drawn every step, as the original does
  if (norm >= config_.pull_radius) a = {-config_.pull * p_[0], -config_.pull * p_[1]};
  const double decay = std::pow(config_.velocity_decay, config_.time_scale);
  for (int i = 0; i < 2; ++i) {
    v_[i] = (v_[i] + config_.time_scale * a[i]) * decay;
    p_[i] += config_.time_scale * v_[i];
  }
}

void SmoothRandomWalk::save(std::vector<uint64_t>& out) const {
  rng_.save(out);
  for (double x : {p_[0], p_[1], v_[0], v_[1]}) out.push_back(std::bit_cast<uint64_t>(x));
}

void SmoothRandomWalk::load(const uint64_t*& in) {
  rng_.load(in);
  for (double* x : {&p_[0], &p_[1], &v_[0], &v_[1]}) *x = std::bit_cast<double>(*in++);
}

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
