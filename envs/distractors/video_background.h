// Video background (Denoised MDP's DMC variants): rendered pixels that match the task's mask rule are
// replaced by the gray value of a natural video frame, which advances one frame per control step and is
// not reset between episodes (configurable).
#pragma once

#include <memory>

#include "envs/distractors/distractor.h"
#include "envs/distractors/video_source.h"
#include "envs/task.h"

namespace dn::envs {

// True where the mask rule selects a pixel as background.
inline bool is_background(uint8_t r, uint8_t g, uint8_t b, BackgroundMask rule) {
  return rule == BackgroundMask::BlueStrictlyGreatest ? (b > r && b > g) : (b >= r && b >= g);
}

// Replace the selected pixels of an RGB frame by a gray frame of the same size.
void replace_background(uint8_t* rgb, const uint8_t* gray, int width, int height, BackgroundMask rule);

// Mean of the patch [h/8, h/8 + h/4) x [w/8, w/8 + w/4) of a gray frame (rows and columns 8..23 at 64x64).
double sensor_patch_mean(const uint8_t* gray, int width, int height);

class VideoBackground final : public Distractor {
 public:
  // The frame sequence is drawn from rng at construction (file order); rng is kept for the start index.
  VideoBackground(const VideoSourceConfig& source, BackgroundMask rule, bool restart_each_episode, Rng rng);

  void reset() override;
  void advance() override;
  void apply(uint8_t* rgb, int width, int height) override;
  std::vector<std::string> noise_state_names() const override;
  void noise_state(double* out) const override;
  void save_state(std::vector<uint64_t>& out) const override;
  void load_state(const uint64_t*& in) override;

  const uint8_t* current_frame() const { return video_.frame(index_); }
  int frame_index() const { return index_; }
  double patch_mean() const { return sensor_patch_mean(current_frame(), video_.width(), video_.height()); }
  const NaturalVideo& video() const { return video_; }

 private:
  Rng rng_;
  NaturalVideo video_;
  BackgroundMask rule_;
  bool restart_each_episode_;
  bool started_ = false;
  int index_ = 0;
};

// Noisy sensor: before each control step, noise = patch_mean/255 - 0.5 of the current background frame.
class NoisySensor final : public Distractor {
 public:
  // reading_scale: the task's sensor offset for noise 1 (reacher 0.06 m, cheetah 10 m/s, walker 1.2 m).
  NoisySensor(const VideoBackground& background, double reading_scale)
      : background_(background), reading_scale_(reading_scale) {}

  void reset() override {}
  void advance() override {}
  void apply(uint8_t*, int, int) override {}
  double sensor_noise() const override { return background_.patch_mean() / 255.0 - 0.5; }
  // The offset the next control step's reading will get (from the displayed background frame).
  std::vector<std::string> noise_state_names() const override { return {"sensor/offset"}; }
  void noise_state(double* out) const override { out[0] = reading_scale_ * sensor_noise(); }
  void save_state(std::vector<uint64_t>&) const override {}  // derived from the background
  void load_state(const uint64_t*&) override {}

 private:
  const VideoBackground& background_;
  double reading_scale_;
};

}  // namespace dn::envs
