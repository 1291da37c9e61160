#include "envs/desk/desk_image.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include "core/error.h"

namespace dn::envs::desk {
namespace {

constexpr int kPrecisionBits = 32 - 8 - 2;  // Pillow's PRECISION_BITS

double sinc(double x) {
  if (x == 0.0) return 1.0;
  x *= std::numbers::pi;
  return std::sin(x) / x;
}

double lanczos3(double x) { return (-3.0 <= x && x < 3.0) ? sinc(x) * sinc(x / 3) : 0.0; }

// For each output index, the first input index, the number of taps and the fixed-point weights.
struct Taps {
  std::vector<int> first, count;
  std::vector<int32_t> weights;  // ksize per output index
  int ksize = 0;
};

Taps lanczos_taps(int in_size, int out_size) {
  const double scale = static_cast<double>(in_size) / out_size;
  const double filter_scale = std::max(scale, 1.0);
  const double support = 3.0 * filter_scale;
  Taps taps;
  taps.ksize = static_cast<int>(std::ceil(support)) * 2 + 1;
  taps.first.resize(static_cast<size_t>(out_size));
  taps.count.resize(static_cast<size_t>(out_size));
  taps.weights.assign(static_cast<size_t>(out_size) * taps.ksize, 0);
  std::vector<double> w(static_cast<size_t>(taps.ksize));
  for (int o = 0; o < out_size; ++o) {
    const double centre = (o + 0.5) * scale;
    const int lo = std::max(static_cast<int>(centre - support + 0.5), 0);
    const int hi = std::min(static_cast<int>(centre + support + 0.5), in_size);
    const int n = hi - lo;
    double total = 0;
    for (int i = 0; i < n; ++i) total += w[static_cast<size_t>(i)] = lanczos3((i + lo - centre + 0.5) / filter_scale);
    for (int i = 0; i < n; ++i) {
      const double k = total != 0.0 ? w[static_cast<size_t>(i)] / total : w[static_cast<size_t>(i)];
      const double fixed = k * (1 << kPrecisionBits);
      taps.weights[static_cast<size_t>(o) * taps.ksize + i] = static_cast<int32_t>(k < 0 ? fixed - 0.5 : fixed + 0.5);
    }
    taps.first[static_cast<size_t>(o)] = lo;
    taps.count[static_cast<size_t>(o)] = n;
  }
  return taps;
}

uint8_t clip8(int32_t acc) { return static_cast<uint8_t>(std::clamp(acc >> kPrecisionBits, 0, 255)); }

}  // namespace

void pil_lanczos_resize(const uint8_t* in, int in_width, int in_height, int in_stride, uint8_t* out, int out_width,
                        int out_height) {
  if (!in || !out || in_width <= 0 || in_height <= 0 || out_width <= 0 || out_height <= 0 || in_stride < 3 * in_width)
    fail(DN_EINVAL, "pil_lanczos_resize: bad image sizes");
  // The taps depend on the sizes only; the desk asks for the same sizes every frame.
  thread_local int cached[4] = {0, 0, 0, 0};
  thread_local Taps vertical, horizontal;
  if (cached[0] != in_width || cached[1] != in_height || cached[2] != out_width || cached[3] != out_height) {
    vertical = lanczos_taps(in_height, out_height);
    horizontal = lanczos_taps(in_width, out_width);
    cached[0] = in_width;
    cached[1] = in_height;
    cached[2] = out_width;
    cached[3] = out_height;
  }
  // Only the input rows the vertical pass reads go through the horizontal pass.
  const int row0 = vertical.first.front();
  const int row1 = vertical.first.back() + vertical.count.back();
  const size_t temp_stride = static_cast<size_t>(out_width) * 3;
  thread_local std::vector<uint8_t> temp;
  thread_local std::vector<int32_t> acc;
  temp.resize(static_cast<size_t>(row1 - row0) * temp_stride);
  for (int y = row0; y < row1; ++y) {
    const uint8_t* src = in + static_cast<size_t>(y) * in_stride;
    uint8_t* dst = &temp[static_cast<size_t>(y - row0) * temp_stride];
    for (int x = 0; x < out_width; ++x) {
      const int32_t* k = &horizontal.weights[static_cast<size_t>(x) * horizontal.ksize];
      const uint8_t* p = src + horizontal.first[static_cast<size_t>(x)] * 3;
      const int n = horizontal.count[static_cast<size_t>(x)];
      int32_t r = 1 << (kPrecisionBits - 1), g = r, b = r;
      for (int i = 0; i < n; ++i, p += 3) {
        r += p[0] * k[i];
        g += p[1] * k[i];
        b += p[2] * k[i];
      }
      dst[x * 3] = clip8(r);
      dst[x * 3 + 1] = clip8(g);
      dst[x * 3 + 2] = clip8(b);
    }
  }
  acc.resize(temp_stride);
  for (int y = 0; y < out_height; ++y) {
    const int32_t* k = &vertical.weights[static_cast<size_t>(y) * vertical.ksize];
    const int first = vertical.first[static_cast<size_t>(y)] - row0, n = vertical.count[static_cast<size_t>(y)];
    std::fill(acc.begin(), acc.end(), 1 << (kPrecisionBits - 1));
    for (int i = 0; i < n; ++i) {
      const uint8_t* row = &temp[static_cast<size_t>(first + i) * temp_stride];
      const int32_t w = k[i];
      for (size_t x = 0; x < temp_stride; ++x) acc[x] += row[x] * w;
    }
    uint8_t* dst = out + static_cast<size_t>(y) * temp_stride;
    for (size_t x = 0; x < temp_stride; ++x) dst[x] = clip8(acc[x]);
  }
}

void crop_and_resize(const uint8_t* rgb180, uint8_t* out96) {
  if (!rgb180 || !out96) fail(DN_EINVAL, "crop_and_resize: null image");
  constexpr int stride = kDeskRenderSize * 3;
  pil_lanczos_resize(rgb180 + static_cast<size_t>(kDeskCropTop) * stride, kDeskRenderSize,
                     kDeskRenderSize - kDeskCropTop, stride, out96, kDeskImageSize, kDeskImageSize);
}

}  // namespace dn::envs::desk
