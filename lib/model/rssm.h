// The transition and inference networks of Denoised MDP (algorithm.md §1.2-1.4): the x prior (with the
// action), the y prior (without), the optional z prior, the joint x/y posterior and the z posterior.
#pragma once

#include <memory>

#include "core/rng.h"
#include "model/latent.h"
#include "nn/modules.h"

namespace dn::model {

// Priors and posteriors of one filtering step, for the KL terms.
struct StepDistributions {
  Gaussian prior_x, post_x, prior_y, post_y, prior_z, post_z;
};

class Transition : public nn::Module {
 public:
  Transition(const LatentSizes& sizes, int64_t action_dim, int64_t embedding_size, float min_std, Rng& init);

  // All-zero state for a batch of `batch` (the state at every episode and chunk start).
  LatentState initial_state(nn::Tape& tape, int64_t batch) const;
  // One filtering step (§1.4): priors from `prev` and `action` (a_{t-1}), posterior from the embedding
  // e_t; returns the posterior state (beliefs, posterior samples) and fills `dists`.
  LatentState observe_step(const LatentState& prev, nn::Var action, nn::Var embedding, Rng& rng,
                           StepDistributions& dists) const;
  // One step of the x prior only (imagination, §4a): reparameterised prior sample.
  void imagine_step(nn::Var& hx, nn::Var& sx, nn::Var action, Rng& rng) const;

  // The parameters of the x prior (frozen during the actor's backward).
  std::vector<nn::Parameter*> x_prior_parameters() const;
  const LatentSizes& sizes() const { return sizes_; }

 private:
  nn::Var x_prior_belief(nn::Var hx, nn::Var sx, nn::Var action) const;
  Gaussian head(const nn::Linear& hidden, const nn::Linear& out, nn::Var belief) const;
  Gaussian gaussian(nn::Var mean, nn::Var raw_std) const;

  LatentSizes sizes_;
  float min_std_;
  // x prior
  nn::Linear x_in_;
  nn::GRUCell x_gru_;
  nn::Linear x_hidden_, x_out_;
  // y prior
  std::unique_ptr<nn::Linear> y_in_, y_hidden_, y_out_;
  std::unique_ptr<nn::GRUCell> y_gru_;
  // z prior
  std::unique_ptr<nn::Linear> z_in_, z_in2_, z_hidden_, z_out_;
  std::unique_ptr<nn::GRUCell> z_gru_;
  // posteriors
  nn::Linear post_hidden_, post_out_;
  std::unique_ptr<nn::Linear> z_post_hidden_, z_post_out_;
};

// Features as the networks consume them: [h^x, s^x] and so on, concatenated on axis 1.
nn::Var x_feature(const LatentState& s);
nn::Var y_feature(const LatentState& s);
nn::Var full_feature(const LatentState& s);

}  // namespace dn::model
