#include "envs/distractors/video_background.h"

#include "core/error.h"

namespace dn::envs {

void replace_background(uint8_t* rgb, const uint8_t* gray, int width, int height, BackgroundMask rule) {
  const int n = width * height;
  for (int i = 0; i < n; ++i) {
    uint8_t* p = rgb + 3 * i;
    if (is_background(p[0], p[1], p[2], rule)) p[0] = p[1] = p[2] = gray[i];
  }
}

double sensor_patch_mean(const uint8_t* gray, int width, int height) {
  const int ph = height / 4, pw = width / 4, y0 = ph / 2, x0 = pw / 2;
  double sum = 0;
  for (int y = y0; y < y0 + ph; ++y)
    for (int x = x0; x < x0 + pw; ++x) sum += gray[y * width + x];
  return sum / (ph * pw);
}

VideoBackground::VideoBackground(const VideoSourceConfig& source, BackgroundMask rule, bool restart_each_episode,
                                 Rng rng)
    : rng_(rng), video_(source, rng_), rule_(rule), restart_each_episode_(restart_each_episode) {
  if (!source.grayscale) fail(DN_EINVAL, "the DMC video background is grayscale");
}

void VideoBackground::reset() {
  // The start frame is drawn once, at the first reset; later episodes continue where the last stopped.
  if (!started_ || restart_each_episode_) index_ = static_cast<int>(rng_.below(static_cast<uint64_t>(video_.size())));
  started_ = true;
}

void VideoBackground::advance() { index_ = (index_ + 1) % video_.size(); }

void VideoBackground::apply(uint8_t* rgb, int width, int height) {
  if (width != video_.width() || height != video_.height())
    fail(DN_EINTERNAL, "video background frames do not match the observation size");
  replace_background(rgb, current_frame(), width, height, rule_);
}

std::vector<std::string> VideoBackground::noise_state_names() const {
  return {"background/frame_index", "background/patch_mean"};
}

void VideoBackground::noise_state(double* out) const {
  out[0] = index_;
  out[1] = patch_mean();
}

void VideoBackground::save_state(std::vector<uint64_t>& out) const {
  rng_.save(out);
  out.push_back(started_ ? 1 : 0);
  out.push_back(static_cast<uint64_t>(index_));
}

void VideoBackground::load_state(const uint64_t*& in) {
  rng_.load(in);
  started_ = *in++ != 0;
  index_ = static_cast<int>(*in++ % static_cast<uint64_t>(video_.size()));
}

}  // namespace dn::envs
