// The learning components of a run, made from its config by the two factories (model/family.h,
// agent/policy_learner.h): what the trainer trains, a checkpoint stores and an agent loads. Code here
// and above sees the components only through their interfaces.
#pragma once

#include <memory>

#include "agent/policy_learner.h"
#include "model/family.h"
#include "nn/safetensors.h"
#include "train/config.h"

namespace dn::train {

class Networks {
  Rng init_rng_;  // first: the components below draw their initial weights from it

 public:
  // image_size: of the env's observations; state_size: of its true state (what model.kind = state acts on).
  Networks(const Config& config, int64_t action_dim, int image_size, int64_t state_size = 0);
  std::unique_ptr<model::WorldModelFamily> model;  // null for model.kind = state, curl and dbc
  std::unique_ptr<agent::PolicyLearner> policy;
  // What the policy acts on: a world model's signal features, the env's true state (model.kind = state),
  // or stacks of the last frames (model.kind = curl, dbc: the learner's own encoder; agent/frame_stack.h).
  enum class Input { world_model, state, frame_stack };
  Input input() const { return input_; }
  bool acts_on_state() const { return input_ == Input::state; }
  bool acts_on_frames() const { return input_ == Input::frame_stack; }
  int frames() const { return frames_; }  // stacked per observation (acts_on_frames)
  // What encoding reads: the world model's feature groups, or a pixel learner's encoder ("encoder", its
  // features), or none (model.kind = state).
  std::vector<model::FeatureGroup> feature_groups() const;

 private:
  Input input_ = Input::world_model;
  int frames_ = 0;

 public:

  // Named tensors for checkpoints, by component: "model.<family>.<parameter>" and
  // "policy.<learner>.<group>.<parameter>"; optimiser moments under "model.<family>.<optimiser>." and
  // "policy.<learner>.<optimiser>." (their steps in the metadata). Checkpoints of the first format
  // ("model.", "actor.", "value." and "model_opt.", ...) still load.
  nn::TensorRefs parameter_tensors() const;
  void load_parameters(const nn::SafetensorsContent& content);
  void export_optimizers(nn::TensorRefs& tensors, nn::Metadata& metadata) const;
  void import_optimizers(const nn::SafetensorsContent& content);

  // The formats parameter_tensors and export_optimizers write (the "format" metadata of each file).
  static constexpr const char* kModelFormat = "denoise-model-2";
  static constexpr const char* kOptimFormat = "denoise-optim-2";
};

}  // namespace dn::train
