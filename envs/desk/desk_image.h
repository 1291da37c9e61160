// The desk observation's image post-step (RD-TV robodesk.py render): the scene is rendered at 180x180
// (min(480, int(96 / 64 * 120))), cropped with PIL's box (0, 25.892, 120, 120) * 1.5, which PIL rounds
// to (0, 39, 180, 180), i.e. 180x141 pixels, and resized to 96x96 with PIL's LANCZOS filter.
#pragma once

#include <cstdint>

namespace dn::envs::desk {

inline constexpr int kDeskRenderSize = 180;
inline constexpr int kDeskImageSize = 96;
inline constexpr int kDeskCropTop = 39;  // round(25.892 * 1.5); the crop keeps rows [39, 180), all columns

// rgb180: kDeskRenderSize^2 RGB (row 0 at the top); out96: kDeskImageSize^2 RGB.
void crop_and_resize(const uint8_t* rgb180, uint8_t* out96);

// PIL's Image.resize(..., Image.LANCZOS) for 3-channel 8-bit images (Pillow's Resample.c algorithm: a
// separable Lanczos-3 filter widened by the downscale factor, so it antialiases; horizontal pass first,
// 8-bit intermediate, 22-bit fixed-point coefficients). cv::INTER_LANCZOS4 differs: a fixed 8-tap
// kernel that aliases when shrinking. `in` has in_stride bytes per row.
void pil_lanczos_resize(const uint8_t* in, int in_width, int in_height, int in_stride, uint8_t* out, int out_width,
                        int out_height);

}  // namespace dn::envs::desk
