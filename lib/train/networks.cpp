#include "train/networks.h"

#include "agent/actor_critic.h"
#include "core/error.h"
#include "model/family.h"
#include "train/run_streams.h"

namespace dn::train {

namespace {

// Tensors of parameters under "prefix" + name.
void add_named(nn::TensorRefs& out, const std::string& prefix, const std::vector<nn::Parameter*>& params) {
  for (const nn::Parameter* p : params) out.emplace_back(prefix + p->name, &p->value);
}

// The part of a checkpoint under `prefix`, with the prefix removed.
nn::SafetensorsContent under(const nn::SafetensorsContent& content, const std::string& prefix) {
  nn::SafetensorsContent sub;
  for (const auto& [name, t] : content.tensors)
    if (name.rfind(prefix, 0) == 0) sub.tensors.emplace(name.substr(prefix.size()), t);
  for (const auto& [key, value] : content.metadata)
    if (key.rfind(prefix, 0) == 0) sub.metadata.emplace(key.substr(prefix.size()), value);
  return sub;
}

std::string model_prefix(const model::WorldModelFamily& m) { return std::string("model.") + m.family() + "."; }
std::string policy_prefix(const agent::PolicyLearner& p) { return std::string("policy.") + p.kind() + "."; }

// The first checkpoint format (sessions before the learner components) named the rssm family's tensors
// "model.", the backprop learner's "actor." and "value.", their optimisers "model_opt.", "actor_opt." and
// "value_opt.": renamed to today's names.
nn::SafetensorsContent upgrade_first_format(const nn::SafetensorsContent& content, const char* first_format) {
  const auto format = content.metadata.find("format");
  if (format == content.metadata.end() || format->second != first_format) return content;
  static const std::pair<const char*, const char*> renames[] = {
      {"model_opt.", "model.rssm.adam."},      {"actor_opt.", "policy.backprop.actor_adam."},
      {"value_opt.", "policy.backprop.value_adam."}, {"model.", "model.rssm."},
      {"actor.", "policy.backprop.actor."},   {"value.", "policy.backprop.value."}};
  auto rename = [](const std::string& name) {
    for (const auto& [from, to] : renames)
      if (name.rfind(from, 0) == 0) return to + name.substr(std::string(from).size());
    return name;
  };
  nn::SafetensorsContent out;
  for (const auto& [name, t] : content.tensors) out.tensors.emplace(rename(name), t);
  for (const auto& [key, value] : content.metadata) out.metadata.emplace(rename(key), value);
  return out;
}

}  // namespace

Networks::Networks(const Config& c, int64_t action_dim, int image_size, int64_t state_size)
    : init_rng_(derive_seed(run_settings(c).train.seed, static_cast<uint64_t>(RunStream::ModelInit))) {
  const std::string kind = run_settings(c).model_kind;
  agent::PolicyConfig pc = policy_config(c);
  if (kind == "state") {
    input_ = Input::state;
  } else if (kind == "curl" || kind == "dbc" || kind == "pisac") {
    input_ = Input::frame_stack;
    frames_ = static_cast<int>(pc.pixel.frames);
    pc.curl.image_size = pc.dbc.image_size = pc.pisac.image_size = image_size;
    state_size = 3 * pc.pixel.frames * image_size * image_size;  // what the learner observes: a stack
  } else {
    model = model::make_world_model(family_config(c, action_dim, image_size), init_rng_);
  }
  policy = agent::make_policy_learner(pc, model.get(), state_size, action_dim, init_rng_);
}

std::vector<model::FeatureGroup> Networks::feature_groups() const {
  if (model) return model->feature_groups();
  if (policy->observation_feature_size() > 0) return {{"encoder", policy->observation_feature_size()}};
  return {};
}

nn::TensorRefs Networks::parameter_tensors() const {
  nn::TensorRefs refs;
  if (model) add_named(refs, model_prefix(*model), model->parameters());
  for (const auto& [group, params] : policy->parameter_groups()) add_named(refs, policy_prefix(*policy) + group + ".", params);
  return refs;
}

void Networks::load_parameters(const nn::SafetensorsContent& file) {
  const nn::SafetensorsContent content = upgrade_first_format(file, "denoise-model-1");
  // Check everything first (nn::load_parameters checks one group), then copy.
  const auto groups = policy->parameter_groups();
  const auto m = model ? under(content, model_prefix(*model)) : nn::SafetensorsContent{};
  size_t expected = model ? model->parameters().size() : 0, found = m.tensors.size();
  std::vector<nn::SafetensorsContent> parts;
  for (const auto& [group, params] : groups) {
    parts.push_back(under(content, policy_prefix(*policy) + group + "."));
    expected += params.size();
    found += parts.back().tensors.size();
  }
  if (found != content.tensors.size() || content.tensors.size() != expected)
    fail(DN_EFORMAT, "checkpoint holds " + std::to_string(content.tensors.size()) + " tensors, the " +
                         (model ? model->kind() : "state") + " model and the " + policy->kind() + " learner have " +
                         std::to_string(expected) + " parameters");
  if (model) nn::load_parameters(m, model->parameters());
  for (size_t g = 0; g < groups.size(); ++g) nn::load_parameters(parts[g], groups[g].second);
}

void Networks::export_optimizers(nn::TensorRefs& tensors, nn::Metadata& metadata) const {
  if (model)
    for (const auto& [name, adam] : std::as_const(*model).optimizers())
      adam->export_state(model_prefix(*model) + name + ".", tensors, metadata);
  for (const auto& [name, adam] : std::as_const(*policy).optimizers())
    adam->export_state(policy_prefix(*policy) + name + ".", tensors, metadata);
}

void Networks::import_optimizers(const nn::SafetensorsContent& file) {
  const nn::SafetensorsContent content = upgrade_first_format(file, "denoise-optim-1");
  if (model)
    for (const auto& [name, adam] : model->optimizers())
      adam->import_state(model_prefix(*model) + name + ".", content.tensors, content.metadata);
  for (const auto& [name, adam] : policy->optimizers())
    adam->import_state(policy_prefix(*policy) + name + ".", content.tensors, content.metadata);
}

}  // namespace dn::train
