// The image augmentations of the Alignment + Uniformity contrastive recipe (Wang & Isola 2020, its STL-10
// example; baselines.md §6.2), drawn independently for each view of a frame, in this order:
//   1. RandomResizedCrop: area fraction U(0.08, 1), aspect exp(U(log 3/4, log 4/3)), up to 10 tries, then
//      the centre crop (torchvision's get_params), resized bilinearly back to the frame's size;
//   2. horizontal flip with probability 0.5;
//   3. ColorJitter(brightness 0.4, contrast 0.4, saturation 0.4, hue 0.4), always applied: the four
//      adjustments in a random order (torch.randperm(4)), factors U(0.6, 1.4) and hue U(-0.4, 0.4), with
//      torchvision's tensor semantics on RGB in [0, 1] (brightness x f; contrast and saturation blend with
//      the grey mean / the grey image; hue shifts H of HSV, mod 1), clamped to [0, 1] after each;
//      (a strength of 0 skips its adjustment);
//   4. RandomGrayscale with probability 0.2 (grey = 0.2989 R + 0.587 G + 0.114 B in all three channels).
// Where the recipe then normalises with STL-10's mean and std, the output here is x - 0.5 (the world-model
// encoder's input range, lib/model/world_model.h frames_to_model_input), so an encoder pretrained on these
// views takes the frames `denoise regress` feeds it unchanged.
#pragma once

#include <cstdint>

#include "core/rng.h"

namespace dn::analysis {

struct CropBox {
  int top = 0, left = 0, height = 0, width = 0;
};

struct ViewAugmentation {
  double scale_min = 0.08, scale_max = 1.0;       // crop area fraction
  double ratio_min = 3.0 / 4.0, ratio_max = 4.0 / 3.0;  // crop aspect (width / height)
  double flip_probability = 0.5;
  double brightness = 0.4, contrast = 0.4, saturation = 0.4, hue = 0.4;
  double grayscale_probability = 0.2;
};

// torchvision's RandomResizedCrop.get_params for an image of height x width.
CropBox random_resized_crop_box(int height, int width, const ViewAugmentation& a, Rng& rng);

// One augmented view of an RGB frame (uint8 HWC, size x size) into out (float CHW, 3 x size x size, in
// [-0.5, 0.5]). The draws, in order: the crop, the flip, the jitter order and its four factors, the
// grayscale coin.
void augment_view(const uint8_t* frame, int size, const ViewAugmentation& a, Rng& rng, float* out);

// The jitter's four adjustments on float RGB HWC in [0, 1], in place (count pixels); each clamps to [0, 1].
void adjust_brightness(float* rgb, int64_t count, float factor);
void adjust_contrast(float* rgb, int64_t count, float factor);
void adjust_saturation(float* rgb, int64_t count, float factor);
void adjust_hue(float* rgb, int64_t count, float shift);  // shift in turns, [-0.5, 0.5]
void to_grayscale(float* rgb, int64_t count);

}  // namespace dn::analysis
