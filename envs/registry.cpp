#include "envs/registry.h"

#include <functional>

#include "core/error.h"
#include "envs/cheetah/cheetah.h"
#include "envs/desk/desk_task.h"
#include "envs/reacher/reacher.h"
#include "envs/walker/walker.h"

namespace dn::envs {
namespace {

struct TaskEntry {
  std::string name;  // "reacher_easy"
  std::string description;
  std::function<std::unique_ptr<Task>()> make;
};

// The four Denoised MDP DMC variants (algorithm.md §5.1).
struct Variant {
  const char* suffix;
  const char* description;
  bool video_background, noisy_sensor, camera_jitter;
};
constexpr Variant kVariants[] = {
    {"noiseless", "no distractor", false, false, false},
    {"video_background", "natural video behind the scene", true, false, false},
    {"video_background_noisy_sensor", "video background; the reward reads a sensor perturbed by the video", true, true, false},
    {"video_background_camera_jitter", "video background; the camera shakes in a smooth random walk", true, false, true},
};

const std::vector<TaskEntry>& tasks() {
  static const std::vector<TaskEntry> table = {
      {"cheetah_run", "DMC cheetah-run: planar runner, reward clip(forward speed / 10, 0, 1)",
       [] { return std::make_unique<CheetahRun>(); }},
      {"walker_walk", "DMC walker-walk: planar biped, reward for standing tall, upright and walking at 1 m/s",
       [] { return std::make_unique<WalkerWalk>(); }},
      {"reacher_easy", "DMC reacher-easy: 2-link arm, reward 1 within 6 cm of the target",
       [] { return std::make_unique<ReacherEasy>(); }},
  };
  return table;
}

// An env's own config with the caller's overrides (an action repeat of 0 keeps the env's).
EnvConfig with_params(EnvConfig config, const EnvParams& params) {
  if (params.action_repeat > 0) config.action_repeat = params.action_repeat;
  if (params.max_control_steps > 0) config.max_control_steps = params.max_control_steps;
  if (params.image_size > 0) config.width = config.height = params.image_size;
  return config;
}

using EnvMaker = std::function<std::unique_ptr<Environment>(uint64_t seed, const EnvParams& params)>;

struct Entry {
  RegisteredEnv info;
  EnvMaker make;
};

EnvMaker dmc_maker(const TaskEntry* task, const Variant* variant) {
  return [task, variant](uint64_t seed, const EnvParams& params) {
    DistractorConfig d;
    d.video_background = variant->video_background;
    d.noisy_sensor = variant->noisy_sensor;
    d.camera_jitter = variant->camera_jitter;
    d.video.directory = params.video_dir;
    d.video.total_frames = params.video_frames;
    d.video_restart_each_episode = params.video_restart_each_episode;
    return std::make_unique<Environment>(task->make(), with_params(EnvConfig{}, params), seed, d);
  };
}

// RoboDesk with a TV (algorithm.md §5.2): its distractors live in the scene, owned by the task.
EnvMaker desk_maker(bool noisy) {
  return [noisy](uint64_t seed, const EnvParams& params) {
    desk::DeskNoiseConfig noise;
    noise.enabled = noisy;
    noise.video.directory = params.video_dir;
    noise.video.total_frames = params.video_frames;
    auto task = std::make_unique<desk::DeskTvGreenHue>(
        noise, Rng(derive_seed(seed, static_cast<uint64_t>(EnvStream::DeskNoise))));
    if (params.image_size > 0 && params.image_size != desk::DeskTvGreenHue::env_config().width)
      fail(DN_EINVAL, "image_size is " + std::to_string(params.image_size) + "; the desk renders " +
                          std::to_string(desk::DeskTvGreenHue::env_config().width) + "x" +
                          std::to_string(desk::DeskTvGreenHue::env_config().height) + " only (or 0: its own)");
    return std::make_unique<Environment>(std::move(task), with_params(desk::DeskTvGreenHue::env_config(), params), seed);
  };
}

const std::vector<Entry>& entries() {
  static const std::vector<Entry> table = [] {
    std::vector<Entry> t;
    for (const auto& task : tasks()) {
      for (const auto& v : kVariants) {
        const std::string id = task.name + "_" + v.suffix;
        t.push_back({{id, id, task.description + "; " + v.description}, dmc_maker(&task, &v)});
      }
      // The bare task name is the noiseless variant.
      t.push_back({{task.name, task.name + "_noiseless", "alias of " + task.name + "_noiseless"},
                   dmc_maker(&task, &kVariants[0])});
    }
    const std::string desk =
        "RoboDesk with a TV: Panda arm at a desk, reward for a green TV, nearing and pressing the green button; "
        "96x96";
    t.push_back({{"desk_tv_green_hue_noisy", "desk_tv_green_hue_noisy",
                  desk + "; TV videos hued by a noisy button sensor, swinging flickering lights, camera shake"},
                 desk_maker(true)});
    t.push_back({{"desk_tv_green_hue_noiseless", "desk_tv_green_hue_noiseless",
                  desk + "; no distractor (black TV hued by the true button position)"},
                 desk_maker(false)});
    return t;
  }();
  return table;
}

}  // namespace

const std::vector<RegisteredEnv>& registered_envs() {
  static const std::vector<RegisteredEnv> list = [] {
    std::vector<RegisteredEnv> l;
    for (const auto& e : entries()) l.push_back(e.info);
    return l;
  }();
  return list;
}

std::unique_ptr<Environment> make_env(const std::string& id, uint64_t seed, const EnvParams& params) {
  if (params.action_repeat < 0)
    fail(DN_EINVAL, "action_repeat is " + std::to_string(params.action_repeat) + "; it must be >= 1 (or 0: the env's own)");
  if (params.image_size != 0 && (params.image_size < 16 || params.image_size > 512))
    fail(DN_EINVAL, "image_size is " + std::to_string(params.image_size) + "; it must be in [16, 512] (or 0: the env's own)");
  if (params.max_control_steps < 0)
    fail(DN_EINVAL, "max_control_steps is " + std::to_string(params.max_control_steps) +
                        "; it must be >= 1 (or 0: the env's own)");
  for (const auto& e : entries()) {
    if (e.info.id == id) return e.make(seed, params);
  }
  std::string valid;
  for (const auto& e : entries()) valid += (valid.empty() ? "" : ", ") + e.info.id;
  fail(DN_ENOTFOUND, "unknown env id '" + id + "'; valid ids: " + valid);
}

}  // namespace dn::envs
