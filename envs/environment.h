// Environment: episode logic around a Task, as dm_control's control.Environment plus Denoised MDP's
// wrapper: seeding, action clipping, action repeat (rewards summed), the time limit, and pixels.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/rng.h"
#include "envs/distractors/distractor.h"
#include "envs/distractors/video_source.h"
#include "envs/render/renderer.h"
#include "envs/task.h"

namespace dn::envs {

struct EnvConfig {
  int action_repeat = 2;         // control steps per agent step
  int max_control_steps = 1000;  // episode length in control steps
  int width = 64;
  int height = 64;
  // Rendered at (width, height) x supersample, then box-filtered: 2 gives the 4 samples per pixel of
  // MuJoCo's offsamples 4 (envs.md §7) at half the cost per step of the 16 that 4 gave before 0.6.
  int supersample = 2;
  // 0: render at the observation size. Otherwise the scene is rendered at render_width x render_height
  // (x supersample, box-filtered) and Task::finish_frame maps it to width x height (the desk: 180x180,
  // cropped and resized to 96x96).
  int render_width = 0;
  int render_height = 0;
};

// Which Denoised MDP distractors wrap the task (the DMC variants of algorithm.md §5.1), in the order
// render -> video background -> camera jitter; the noisy sensor reads the background.
struct DistractorConfig {
  bool video_background = false;
  bool noisy_sensor = false;   // requires video_background
  bool camera_jitter = false;
  VideoSourceConfig video;
  bool video_restart_each_episode = false;  // Denoised MDP never restarts the video at a reset
};

struct EnvInfo {
  int action_dim, obs_height, obs_width, obs_channels, state_dim, noise_state_dim, max_episode_steps, action_repeat;
  double control_timestep, physics_timestep;
};

struct StepOutcome {
  double reward = 0;
  bool terminated = false;
  bool truncated = false;
  int episode_step = 0;  // agent steps so far in this episode
  int control_steps = 0; // control steps this agent step took: action_repeat, fewer at a time limit it does not divide
};

// Fixed ids of the env's child random streams (see architecture.md, "Randomness").
enum class EnvStream : uint64_t { InitialState = 1, VideoBackground = 2, CameraJitter = 3, DeskNoise = 4 };

class Environment {
 public:
  Environment(std::unique_ptr<Task> task, const EnvConfig& config, uint64_t seed,
              const DistractorConfig& distractors = {});

  EnvInfo info() const;
  size_t observation_size() const;

  // Both write the observation into obs when obs is non-null (obs_size checked first; nothing changes
  // on an error). A null obs with obs_size 0 skips rendering.
  void reset(uint8_t* obs, size_t obs_size);
  StepOutcome step(const float* action, size_t action_dim, uint8_t* obs, size_t obs_size);
  void state(double* out, size_t n) const;
  // The noiseless twin of the current observation: the same physics state rendered without the
  // distractor layers (no video background, no camera jitter), into obs (obs_size checked). It draws
  // no randomness and changes nothing, so the episode continues as if it had not been called. Throws
  // DN_EINVAL for an env whose distractors are part of its scene (the desk), DN_ESTATE before a reset.
  void render_noiseless(uint8_t* obs, size_t obs_size);
  // The true state of every distractor (names from noise_state_names()); empty for noiseless envs.
  void noise_state(double* out, size_t n) const;
  const std::vector<std::string>& noise_state_names() const { return noise_names_; }

  Task& task() { return *task_; }
  bool episode_running() const { return episode_running_; }

  // The random state between episodes (the env's RNG streams and its distractor processes), for
  // checkpoints: loaded into an env built with the same id and seed, the same episodes follow.
  // Throws DN_ESTATE during an episode (the physics state is not part of it).
  std::vector<uint64_t> save_random_state() const;
  void load_random_state(const std::vector<uint64_t>& state);

 private:
  void check_obs_buffer(const uint8_t* obs, size_t obs_size) const;
  void render(uint8_t* obs);
  void render_scene(uint8_t* obs);  // the task's scene at the observation size, before the layers

  std::unique_ptr<Task> task_;
  EnvConfig config_;
  Rng init_rng_;
  render::Renderer renderer_;
  render::Scene scene_;
  render::Camera camera_;
  std::vector<std::unique_ptr<Distractor>> layers_;  // in application order
  std::vector<std::string> noise_names_;
  std::vector<size_t> layer_noise_dims_;
  size_t layers_noise_dim_ = 0;  // the layers' share of noise_names_; the task's follows
  std::vector<uint8_t> rendered_;  // the frame at the render size, when it differs from the observation's
  std::vector<double> clipped_action_;
  bool episode_running_ = false;
  bool has_reset_ = false;
  int control_steps_ = 0;
};

}  // namespace dn::envs
