#include "regress/contrastive_augment.h"

#include <algorithm>
#include <array>
#include <cmath>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace dn::analysis {

namespace {

constexpr float kGrey[3] = {0.2989f, 0.587f, 0.114f};  // torchvision's rgb_to_grayscale weights

float grey(const float* p) { return kGrey[0] * p[0] + kGrey[1] * p[1] + kGrey[2] * p[2]; }
float clamp01(float v) { return std::clamp(v, 0.0f, 1.0f); }

// torch.randint(lo, hi) for hi > lo: uniform over [lo, hi).
int uniform_int(int lo, int hi, Rng& rng) { return lo + static_cast<int>(rng.below(static_cast<uint64_t>(hi - lo))); }

}  // namespace

CropBox random_resized_crop_box(int height, int width, const ViewAugmentation& a, Rng& rng) {
  const double area = static_cast<double>(height) * width;
  const double log_lo = std::log(a.ratio_min), log_hi = std::log(a.ratio_max);
  for (int attempt = 0; attempt < 10; ++attempt) {
    const double target = area * rng.uniform(a.scale_min, a.scale_max);
    const double aspect = std::exp(rng.uniform(log_lo, log_hi));
    const int w = static_cast<int>(std::lround(std::sqrt(target * aspect)));
    const int h = static_cast<int>(std::lround(std::sqrt(target / aspect)));
    if (w > 0 && w <= width && h > 0 && h <= height) {
      const int top = uniform_int(0, height - h + 1, rng);
      const int left = uniform_int(0, width - w + 1, rng);
      return {top, left, h, w};
    }
  }
  // torchvision's fallback: the centre crop at the nearest allowed aspect
  const double in_ratio = static_cast<double>(width) / height;
  int w = width, h = height;
  if (in_ratio < a.ratio_min) {
    h = static_cast<int>(std::lround(w / a.ratio_min));
  } else if (in_ratio > a.ratio_max) {
    w = static_cast<int>(std::lround(h * a.ratio_max));
  }
  return {(height - h) / 2, (width - w) / 2, h, w};
}

void adjust_brightness(float* rgb, int64_t count, float factor) {
  for (int64_t i = 0; i < 3 * count; ++i) rgb[i] = clamp01(rgb[i] * factor);
}

void adjust_contrast(float* rgb, int64_t count, float factor) {
  double sum = 0;
  for (int64_t i = 0; i < count; ++i) sum += grey(rgb + 3 * i);
  const float mean = static_cast<float>(sum / static_cast<double>(count));
  for (int64_t i = 0; i < 3 * count; ++i) rgb[i] = clamp01(factor * rgb[i] + (1.0f - factor) * mean);
}

void adjust_saturation(float* rgb, int64_t count, float factor) {
  for (int64_t i = 0; i < count; ++i) {
    float* p = rgb + 3 * i;
    const float g = grey(p);
    for (int c = 0; c < 3; ++c) p[c] = clamp01(factor * p[c] + (1.0f - factor) * g);
  }
}

void adjust_hue(float* rgb, int64_t count, float shift) {
  cv::Mat m(1, static_cast<int>(count), CV_32FC3, rgb);
  cv::cvtColor(m, m, cv::COLOR_RGB2HSV);  // float: H in [0, 360), S and V in [0, 1]
  const float degrees = 360.0f * shift;
  for (int64_t i = 0; i < count; ++i) {
    float& h = rgb[3 * i];
    h = std::fmod(h + degrees, 360.0f);
    if (h < 0) h += 360.0f;
  }
  cv::cvtColor(m, m, cv::COLOR_HSV2RGB);
  for (int64_t i = 0; i < 3 * count; ++i) rgb[i] = clamp01(rgb[i]);
}

void to_grayscale(float* rgb, int64_t count) {
  for (int64_t i = 0; i < count; ++i) {
    float* p = rgb + 3 * i;
    const float g = grey(p);
    p[0] = p[1] = p[2] = g;
  }
}

void augment_view(const uint8_t* frame, int size, const ViewAugmentation& a, Rng& rng, float* out) {
  const CropBox box = random_resized_crop_box(size, size, a, rng);
  const cv::Mat source(size, size, CV_8UC3, const_cast<uint8_t*>(frame));
  cv::Mat crop;
  source(cv::Rect(box.left, box.top, box.width, box.height)).convertTo(crop, CV_32FC3, 1.0 / 255.0);
  cv::Mat view;
  cv::resize(crop, view, cv::Size(size, size), 0, 0, cv::INTER_LINEAR);
  if (rng.uniform() < a.flip_probability) cv::flip(view, view, 1);
  float* rgb = view.ptr<float>();
  const int64_t count = int64_t{size} * size;
  // torchvision's ColorJitter.get_params: the order first, then the four factors (all four drawn, so the
  // stream does not depend on the strengths; a strength of 0 skips its adjustment, as torchvision's None).
  std::array<int, 4> order{0, 1, 2, 3};
  for (int i = 3; i > 0; --i) std::swap(order[static_cast<size_t>(i)], order[rng.below(static_cast<uint64_t>(i + 1))]);
  const float b = static_cast<float>(rng.uniform(1 - a.brightness, 1 + a.brightness));
  const float c = static_cast<float>(rng.uniform(1 - a.contrast, 1 + a.contrast));
  const float s = static_cast<float>(rng.uniform(1 - a.saturation, 1 + a.saturation));
  const float h = static_cast<float>(rng.uniform(-a.hue, a.hue));
  for (const int op : order) {
    switch (op) {
      case 0: if (a.brightness > 0) adjust_brightness(rgb, count, b); break;
      case 1: if (a.contrast > 0) adjust_contrast(rgb, count, c); break;
      case 2: if (a.saturation > 0) adjust_saturation(rgb, count, s); break;
      default: if (a.hue > 0) adjust_hue(rgb, count, h); break;
    }
  }
  if (rng.uniform() < a.grayscale_probability) to_grayscale(rgb, count);
  for (int64_t i = 0; i < count; ++i)
    for (int ch = 0; ch < 3; ++ch) out[ch * count + i] = rgb[3 * i + ch] - 0.5f;
}

}  // namespace dn::analysis
