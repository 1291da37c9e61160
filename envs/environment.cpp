#include "envs/environment.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "envs/distractors/camera_jitter.h"
#include "envs/distractors/video_background.h"

namespace dn::envs {

Environment::Environment(std::unique_ptr<Task> task, const EnvConfig& config, uint64_t seed,
                         const DistractorConfig& distractors)
    : task_(std::move(task)),
      config_(config),
      init_rng_(derive_seed(seed, static_cast<uint64_t>(EnvStream::InitialState))),
      renderer_(config.render_width > 0 ? config.render_width : config.width,
                config.render_height > 0 ? config.render_height : config.height, config.supersample),
      clipped_action_(task_->action_dim()) {
  if (config.action_repeat < 1 || config.max_control_steps < config.action_repeat)
    fail(DN_EINVAL, "action_repeat is " + std::to_string(config.action_repeat) + "; it must be in [1, " +
                        std::to_string(config.max_control_steps) + "] (the episode's control steps)");
  if (distractors.noisy_sensor && !distractors.video_background)
    fail(DN_EINVAL, "the noisy sensor reads the video background, which is off");
  if (distractors.video_background) {
    VideoSourceConfig video = distractors.video;
    video.width = config.width;
    video.height = config.height;
    auto background = std::make_unique<VideoBackground>(
        video, task_->background_mask(), distractors.video_restart_each_episode,
        Rng(derive_seed(seed, static_cast<uint64_t>(EnvStream::VideoBackground))));
    if (distractors.noisy_sensor) {
      const double scale = task_->sensor_offset(1.0);
      auto sensor = std::make_unique<NoisySensor>(*background, scale);
      layers_.push_back(std::move(background));
      layers_.push_back(std::move(sensor));
    } else {
      layers_.push_back(std::move(background));
    }
  }
  if (distractors.camera_jitter) {
    // The same shake relative to the frame at every size (the paper's 120 pixels per unit are at 64).
    SmoothRandomWalkConfig walk;
    walk.pixels_per_unit *= config.width / 64.0;
    layers_.push_back(std::make_unique<CameraJitter>(walk, Rng(derive_seed(seed, static_cast<uint64_t>(EnvStream::CameraJitter)))));
  }
  for (const auto& layer : layers_) {
    auto names = layer->noise_state_names();
    layer_noise_dims_.push_back(names.size());
    noise_names_.insert(noise_names_.end(), names.begin(), names.end());
  }
  layers_noise_dim_ = noise_names_.size();
  const auto task_names = task_->noise_state_names();
  noise_names_.insert(noise_names_.end(), task_names.begin(), task_names.end());
  if (renderer_.width() != config.width || renderer_.height() != config.height)
    rendered_.resize(static_cast<size_t>(renderer_.width()) * renderer_.height() * 3);
}

EnvInfo Environment::info() const {
  const double physics_dt = task_->physics_timestep();
  return EnvInfo{task_->action_dim(),
                 config_.height,
                 config_.width,
                 3,
                 task_->state_dim(),
                 static_cast<int>(noise_names_.size()),
                 (config_.max_control_steps + config_.action_repeat - 1) / config_.action_repeat,
                 config_.action_repeat,
                 physics_dt * task_->physics_steps_per_control_step(),
                 physics_dt};
}

size_t Environment::observation_size() const {
  return static_cast<size_t>(config_.height) * config_.width * 3;
}

void Environment::check_obs_buffer(const uint8_t* obs, size_t obs_size) const {
  if (!obs) {
    if (obs_size != 0) fail(DN_EINVAL, "obs is NULL but obs_size is " + std::to_string(obs_size));
    return;
  }
  if (obs_size < observation_size())
    fail(DN_EBUFSIZE, "observation buffer of " + std::to_string(obs_size) + " bytes is too small: " +
                          std::to_string(observation_size()) + " needed (" + std::to_string(config_.height) +
                          "x" + std::to_string(config_.width) + "x3 uint8)");
}

void Environment::render_scene(uint8_t* obs) {
  task_->describe_scene(scene_, camera_);
  if (rendered_.empty()) {
    renderer_.render(scene_, camera_, obs);
  } else {
    renderer_.render(scene_, camera_, rendered_.data());
    task_->finish_frame(rendered_.data(), renderer_.width(), renderer_.height(), obs, config_.width, config_.height);
  }
}

void Environment::render(uint8_t* obs) {
  render_scene(obs);
  for (const auto& layer : layers_) layer->apply(obs, config_.width, config_.height);
}

void Environment::render_noiseless(uint8_t* obs, size_t obs_size) {
  if (!obs) fail(DN_EINVAL, "obs is NULL");
  check_obs_buffer(obs, obs_size);
  if (!has_reset_) fail(DN_ESTATE, "render before reset: call dn_env_reset first");
  if (noise_names_.size() > layers_noise_dim_)
    fail(DN_EINVAL, "this env's distractors are part of its scene: it has no noiseless twin render");
  render_scene(obs);
}

void Environment::reset(uint8_t* obs, size_t obs_size) {
  check_obs_buffer(obs, obs_size);
  task_->initialize_episode(init_rng_);
  for (const auto& layer : layers_) layer->reset();
  control_steps_ = 0;
  episode_running_ = true;
  has_reset_ = true;
  if (obs) render(obs);
}

StepOutcome Environment::step(const float* action, size_t action_dim, uint8_t* obs, size_t obs_size) {
  if (!has_reset_) fail(DN_ESTATE, "step before reset: call dn_env_reset first");
  if (!episode_running_) fail(DN_ESTATE, "the episode has ended (truncated at the time limit): call dn_env_reset");
  if (!action) fail(DN_EINVAL, "action is NULL");
  const size_t expected = clipped_action_.size();
  if (action_dim != expected)
    fail(DN_EINVAL, "action has " + std::to_string(action_dim) + " values, the env expects " + std::to_string(expected));
  for (size_t i = 0; i < expected; ++i)
    if (!std::isfinite(action[i]))
      fail(DN_EINVAL, "action[" + std::to_string(i) + "] is " + (std::isnan(action[i]) ? "NaN" : "infinite"));
  check_obs_buffer(obs, obs_size);

  for (size_t i = 0; i < expected; ++i) clipped_action_[i] = std::clamp(static_cast<double>(action[i]), -1.0, 1.0);
  StepOutcome out;
  for (int r = 0; r < config_.action_repeat; ++r) {
    double sensor_noise = 0.0;
    for (const auto& layer : layers_) sensor_noise += layer->sensor_noise();
    task_->control_step(clipped_action_.data());
    out.reward += task_->reward(sensor_noise);
    ++control_steps_;
    ++out.control_steps;
    out.truncated = control_steps_ >= config_.max_control_steps;
    // As in Denoised MDP, the noise processes do not advance on the control step that ends the episode.
    if (out.truncated) break;  // a repeat that does not divide the time limit ends the episode early
    for (const auto& layer : layers_) layer->advance();
  }
  out.episode_step = (control_steps_ + config_.action_repeat - 1) / config_.action_repeat;
  episode_running_ = !out.truncated;
  if (obs) render(obs);
  return out;
}

void Environment::state(double* out, size_t n) const {
  if (!out) fail(DN_EINVAL, "state buffer is NULL");
  const size_t dim = static_cast<size_t>(task_->state_dim());
  if (n < dim) fail(DN_EBUFSIZE, "state buffer of " + std::to_string(n) + " doubles is too small: " + std::to_string(dim) + " needed");
  if (!has_reset_) fail(DN_ESTATE, "no state before the first reset: call dn_env_reset first");
  task_->state(out);
}

void Environment::noise_state(double* out, size_t n) const {
  if (!out && !noise_names_.empty()) fail(DN_EINVAL, "noise state buffer is NULL");
  if (n < noise_names_.size())
    fail(DN_EBUFSIZE, "noise state buffer of " + std::to_string(n) + " doubles is too small: " +
                          std::to_string(noise_names_.size()) + " needed");
  if (!has_reset_) fail(DN_ESTATE, "no noise state before the first reset: call dn_env_reset first");
  for (size_t i = 0; i < layers_.size(); ++i) {
    layers_[i]->noise_state(out);
    out += layer_noise_dims_[i];
  }
  if (noise_names_.size() > layers_noise_dim_) task_->noise_state(out);
}

std::vector<uint64_t> Environment::save_random_state() const {
  if (episode_running_) fail(DN_ESTATE, "the env's random state can only be saved between episodes");
  std::vector<uint64_t> out{has_reset_ ? 1u : 0u};
  init_rng_.save(out);
  for (const auto& layer : layers_) layer->save_state(out);
  task_->save_random_state(out);
  return out;
}

void Environment::load_random_state(const std::vector<uint64_t>& state) {
  std::vector<uint64_t> expected = save_random_state();  // also checks that no episode runs
  if (state.size() != expected.size())
    fail(DN_EFORMAT, "env random state has " + std::to_string(state.size()) + " words, this env needs " +
                         std::to_string(expected.size()));
  const uint64_t* in = state.data();
  has_reset_ = *in++ != 0;
  init_rng_.load(in);
  for (const auto& layer : layers_) layer->load_state(in);
  task_->load_random_state(in);
}

}  // namespace dn::envs
