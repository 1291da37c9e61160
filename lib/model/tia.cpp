#include "model/tia.h"

#include "core/error.h"

namespace dn::model {

using nn::Var;

namespace {

const WorldModelConfig& checked(const WorldModelConfig& c) {
  if (c.sizes.has_z()) fail(DN_EINVAL, "model.kind = tia has two latents (task x, distractor y): set the z sizes to 0");
  if (!c.sizes.has_y()) fail(DN_EINVAL, "model.kind = tia needs a distractor latent: model.y sizes must be > 0");
  return c;
}

LatentSizes single(int64_t belief, int64_t state) { return {belief, state, 0, 0, 0, 0}; }

std::vector<int64_t> two_hidden(int64_t width) { return {width, width}; }

}  // namespace

// Construction order = the order the initial weights are drawn: task branch, distractor branch, the
// joint decoder, then the reward heads.
TiaNetwork::TiaNetwork(const WorldModelConfig& c, Rng& init)
    : task_encoder(checked(c).image_size, c.cnn_depth, c.embedding_size, init, c.conv_style),
      distractor_encoder(c.image_size, c.cnn_depth, c.embedding_size, init, c.conv_style),
      task_transition(single(c.sizes.x_belief, c.sizes.x_state), c.action_dim, c.embedding_size, c.min_std, init),
      distractor_transition(single(c.sizes.y_belief, c.sizes.y_state), c.action_dim, c.embedding_size, c.min_std, init),
      task_decoder(c.image_size, c.sizes.x_feature(), c.decoder_hidden, c.cnn_depth, init, 6, c.conv_style),
      distractor_decoder(c.image_size, c.sizes.y_feature(), c.decoder_hidden, c.cnn_depth, init, 6, c.conv_style),
      distractor_only_decoder(c.image_size, c.sizes.y_feature(), c.decoder_hidden, c.cnn_depth, init, 3, c.conv_style),
      mask(6, 1, 1, 1, init),
      task_reward(c.sizes.x_feature(), two_hidden(c.reward_hidden), 1, init),
      adversarial_reward(c.sizes.y_feature(), two_hidden(c.reward_hidden), 1, init),
      config_(c) {
  register_module("task_encoder", task_encoder);
  register_module("task_transition", task_transition);
  register_module("task_reward", task_reward);
  register_module("distractor_encoder", distractor_encoder);
  register_module("distractor_transition", distractor_transition);
  register_module("distractor_only_decoder", distractor_only_decoder);
  register_module("task_decoder", task_decoder);
  register_module("distractor_decoder", distractor_decoder);
  register_module("mask", mask);
  register_module("adversarial_reward", adversarial_reward);
}

TiaImages TiaNetwork::compose(Var task_features, Var distractor_features) const {
  const int64_t rgb_mask[2] = {3, 3};
  const auto task = nn::split(task_decoder(task_features), 1, rgb_mask);
  const auto distractor = nn::split(distractor_decoder(distractor_features), 1, rgb_mask);
  TiaImages out;
  out.task = task[0];
  out.distractor = distractor[0];
  out.mask = nn::sigmoid(mask(nn::concat({task[1], distractor[1]}, 1)));  // [N, 1, S, S], broadcast over RGB
  // m * mu+ + (1 - m) * mu- = mu- + m * (mu+ - mu-): the mask weighs the task image.
  out.joint = out.distractor + out.mask * (out.task - out.distractor);
  return out;
}

}  // namespace dn::model
