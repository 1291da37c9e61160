// CURL (Laskin et al. 2020; baselines.md §4): the pixel SAC core (agent/pixel_sac.h) with a bilinear
// InfoNCE between two random crops of the same stacked frames, the key encoder the target encoder. The
// policy learner of model.kind = curl.
//
// One update on B transitions (o, a, r, o'), each stack cropped three times independently: the anchor
// (also the RL observation), the positive, and o'. Then critic_step, actor_step and update_targets of the
// core (at their intervals), and every update the contrastive step: logits_ij = f(anchor_i)^T W
// f'(positive_j), L = cross-entropy(logits, i); the encoder Adam steps f and the contrastive Adam steps W
// and, with double_contrastive_step (the official code's quirk, its issues #20 and #28), f a second time
// with its own moments. The InfoNCE's negatives are the other rows of the batch: a data-parallel run
// (lib/dist) contrasts within each rank's rows.
#pragma once

#include "agent/pixel_sac.h"

namespace dn::agent {

struct CurlConfig : PixelSacConfig {
  double encoder_lr = 1e-3;  // both contrastive Adams
  bool double_contrastive_step = true;
};

// Bilinear InfoNCE: logits [B, B] = anchors [B, D] W [D, D] keys^T, cross-entropy with target i per row
// (the row maximum taken out first, which changes neither value nor gradient). Mean over rows.
nn::Var bilinear_info_nce(nn::Var anchors, nn::Var w, nn::Var keys);

class Curl final : public PixelSac {
 public:
  Curl(int64_t action_dim, const CurlConfig& config, Rng& init);  // draws the core's, then W (U[0, 1))
  const char* kind() const override { return "curl"; }
  // batch.pixels [2, B, 3F, S, S] (row 0: o, row 1: o'), actions [2, B, A] and rewards [2, B] (row 1).
  // Metrics "policy/q_loss", "policy/actor_loss", "policy/alpha", "policy/curl_loss", "policy/curl_accuracy",
  // ... `rng` draws the crops, then the SAC samples.
  model::Metrics update(nn::Tape& tape, const PolicyBatch& batch, Rng& rng) override;
  nn::Parameter& bilinear() const { return *w_; }

 private:
  std::vector<std::pair<std::string, std::vector<nn::Parameter*>>> extra_groups() const override;
  std::vector<std::pair<std::string, nn::Adam*>> extra_optimizers() override;

  CurlConfig curl_;
  std::unique_ptr<nn::Parameter> w_;
  std::unique_ptr<nn::Adam> encoder_opt_, curl_encoder_opt_, curl_w_opt_;
};

}  // namespace dn::agent
