// The env registry: ids (the Denoised MDP spellings, plus aliases) and how to build each env.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "envs/environment.h"

namespace dn::envs {

struct RegisteredEnv {
  std::string id;
  std::string canonical_id;  // equal to id unless this is an alias
  std::string description;
};

// Options a user may set when creating an env (the C API's dn_env_params).
struct EnvParams {
  std::string video_dir;            // empty: $DENOISE_VIDEO_DIR, else the built-in opencv-doc videos
  int video_frames = 1000;          // frames kept from the shuffled video list
  bool video_restart_each_episode = false;
  int action_repeat = 0;            // control steps per agent step; 0: the env's own (2 for every env here)
  int max_control_steps = 0;        // time limit in control steps; 0: the env's own (1000 for every env here)
  // Square observations of this many pixels; 0: the env's own (64 for the DMC ids, 96 for the desk). The
  // DMC ids render any size from 16 to 512, their distractors with them: the video background is resized
  // to it, the noisy sensor reads the same fraction of the frame, the camera jitter moves the same fraction
  // (120 pixels per unit at 64). The desk renders 96 only.
  int image_size = 0;
};

// All ids in registration order (canonical ids and aliases). Thread-safe (built once).
const std::vector<RegisteredEnv>& registered_envs();

// Build an env by id; throws dn::Error(DN_ENOTFOUND) naming the valid ids for an unknown one.
std::unique_ptr<Environment> make_env(const std::string& id, uint64_t seed, const EnvParams& params = {});

}  // namespace dn::envs
