// A Task is one simulated system with its reward, in dm_control's sense: it owns the physics, draws the
// initial state of an episode, advances one control step, and describes what the camera sees. Episode
// logic (time limit, action repeat, seeding, pixels) lives in Environment, not here.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/rng.h"
#include "envs/render/scene.h"

namespace dn::envs {

// Which rendered pixels a video background replaces (Denoised MDP, algorithm.md §5.1).
enum class BackgroundMask {
  BlueStrictlyGreatest,  // 'dbc' rule, B > R and B > G: cheetah, reacher
  BlueAmongGreatest,     // 'argmax' rule, B >= R and B >= G: walker (its grey floor is replaced too)
};

class Task {
 public:
  virtual ~Task() = default;

  virtual int action_dim() const = 0;
  virtual int state_dim() const = 0;
  virtual double physics_timestep() const = 0;
  virtual int physics_steps_per_control_step() const = 0;

  // Reset the physics to a random initial state drawn from rng.
  virtual void initialize_episode(Rng& rng) = 0;
  // Hold `action` (action_dim values, already clipped to [-1, 1]) for one control step.
  virtual void control_step(const double* action) = 0;
  // Reward of the state reached by the last control step. `sensor_noise` (in [-0.5, 0.5]; 0 when the
  // noisy-sensor distractor is off) perturbs the task's reward-relevant reading before the reward is
  // computed, each task by its own scale (cheetah speed += 10 n, walker height += 1.2 n, reacher
  // distance += 0.06 n).
  virtual double reward(double sensor_noise) const = 0;
  // The task's sensor perturbation for a given noise value, in the reading's units (for the noise state).
  virtual double sensor_offset(double sensor_noise) const = 0;
  virtual BackgroundMask background_mask() const { return BackgroundMask::BlueStrictlyGreatest; }
  // The true low-dimensional state (state_dim values).
  virtual void state(double* out) const = 0;
  // The current scene and the pixel camera.
  virtual void describe_scene(render::Scene& scene, render::Camera& camera) const = 0;

  // Task-owned noise (distractors that live in the scene, such as the desk's TV, lights and camera;
  // none by default). Environment appends these after its distractor layers' entries in
  // noise_state() and in its saved random state.
  virtual std::vector<std::string> noise_state_names() const { return {}; }
  virtual void noise_state(double* /*out*/) const {}
  virtual void save_random_state(std::vector<uint64_t>& /*out*/) const {}
  virtual void load_random_state(const uint64_t*& /*in*/) {}

  // Maps a frame rendered at EnvConfig's render size to the observation size (a crop and resize).
  // Environment calls it only when the two sizes differ; a task with such a config must override it.
  virtual void finish_frame(const uint8_t* /*rendered*/, int /*rendered_width*/, int /*rendered_height*/,
                            uint8_t* /*out*/, int /*width*/, int /*height*/) const {
    fail(DN_EINTERNAL, "the env renders at a size other than its observation's, but its task has no finish_frame");
  }
};

}  // namespace dn::envs
