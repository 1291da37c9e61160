#include "train/region_eval.h"

#include "core/error.h"
#include "core/rng.h"
#include "train/run_env.h"
#include "train/run_streams.h"

namespace dn::train {

bool has_region_eval(const RunSettings& settings) {
  // Camera jitter moves every pixel, so equality with the twin no longer marks the agent.
  const std::string& id = settings.env.id;
  return Config::has_video_background(id) && id.find("camera_jitter") == std::string::npos;
}

uint64_t region_eval_seed(const RunSettings& settings) {
  return derive_seed(settings.test.seed, static_cast<uint64_t>(RunStream::RegionEval));
}

RegionSet collect_region_set(const RunSettings& settings, uint64_t seed, int64_t steps) {
  auto env = make_run_env(settings, seed);
  const envs::EnvInfo info = env->info();
  if (steps < 1 || steps > info.max_episode_steps)
    fail(DN_EINVAL, "region set: steps must be in [1, " + std::to_string(info.max_episode_steps) + "]");
  const size_t frame = env->observation_size();
  const size_t A = static_cast<size_t>(info.action_dim);
  RegionSet set;
  set.steps = steps;
  set.frames.resize(frame * static_cast<size_t>(steps));
  set.clean.resize(set.frames.size());
  set.actions.assign(A * static_cast<size_t>(steps), 0.0f);
  Rng rng(derive_seed(seed, 1));
  env->reset(set.frames.data(), frame);
  env->render_noiseless(set.clean.data(), frame);
  for (int64_t t = 1; t < steps; ++t) {
    float* a = set.actions.data() + static_cast<size_t>(t) * A;
    for (size_t i = 0; i < A; ++i) a[i] = static_cast<float>(rng.uniform(-1, 1));
    env->step(a, A, set.frames.data() + frame * static_cast<size_t>(t), frame);
    env->render_noiseless(set.clean.data() + frame * static_cast<size_t>(t), frame);
  }
  const int64_t pixels = static_cast<int64_t>(set.frames.size() / 3);
  set.foreground = analysis::foreground_mask(set.frames.data(), set.clean.data(), pixels);
  return set;
}

analysis::RegionErrors region_errors(const model::WorldModelFamily& model, const RegionSet& set, uint64_t seed, bool on_clean) {
  return analysis::region_errors(model, (on_clean ? set.clean : set.frames).data(), set.foreground.data(),
                                 set.actions.data(), set.steps, seed);
}

}  // namespace dn::train
