// Benchmarks of training updates (`denoise bench train`; library dn_bench, namespace dn::bench, on top of
// dn_train), each on synthetic batches built from the options alone (seeded):
//   model_update       a world-model update (observe, backward, clip, Adam), as Trainer::train_round runs it
//   policy_update      a backprop policy update (imagination from every posterior x state, actor and value
//                      Adam steps)
//   latent_sac_update  one LatentSac update (policy.kind = sac on the preset's world model) on a trained
//                      batch of B x L signal features: (L - 1) x B transitions, rewards from the family's
//                      r_x head (its forward is part of the update, as in training)
//   state_sac_update   one state-SAC update (the config of apply_model_variant("state", preset): default 2 x 256
//                      and batch 256, paper 2 x 1024 and batch 1024) on a fixed batch of env states
//   curl_update, dbc_update, pisac_update  one update of the model-free pixel baselines (the config of
//                      apply_model_variant("curl", "dbc" or "pisac", preset)) on B windows of random 3-frame
//                      stacks at the variant's render size (CURL 100, cropped to 84; DBC and PI-SAC 84; windows
//                      of 2 steps, PI-SAC's of 5; PI-SAC with initial_feature_steps 0, so that every update
//                      is a whole one: SAC, then CEB)
// and this process's peak resident set (/proc/self/status).
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

namespace dn::bench {

struct TrainBenchOptions {
  std::string preset = "paper";
  std::string model;     // "" keeps the preset's; "denoised", "dreamer" or "tia" (state_sac_update: always "state")
  int64_t batch = 0;     // <= 0: the preset's train.batch_size (state_sac_update: the state variant's)
  int64_t chunk = 0;     // <= 0: the preset's train.chunk_length (state_sac_update: the state variant's, 2)
  int64_t action_dim = 6;
  int threads = 2;
  int repeats = 3;
  bool model_update = true, policy_update = true;
  bool latent_sac_update = false, state_sac_update = false;
  bool curl_update = false, dbc_update = false, pisac_update = false;
  int64_t state_dim = 17;  // state_sac_update: the env state's length (17: cheetah; action_dim 6)
  uint64_t seed = 0;
  bool release_grads = true;  // nn::Tape::set_release_grads on the update tape
  std::vector<std::string> settings;  // "key=value" config settings applied after batch and chunk
};

struct TrainBenchRow {
  std::string name;  // "model_update", "policy_update", "latent_sac_update", "state_sac_update", "curl_update", "dbc_update"
  int64_t batch = 0, chunk = 0;
  int threads = 0, repeats = 0;
  double ms = 0, ms_min = 0;  // median and fastest of `repeats` runs after two warm-ups (nn::time_runs)
  double peak_rss_mb = 0;     // this process's VmHWM after the row (MiB); 0 if unavailable. A policy row
                              // run alone excludes the forward pass that makes its start states.
  double flops = 0;           // FLOPs of one update: its matrix products, counted from their shapes (nn/flops.h)
  double peak_gflops = 0;     // the GEMM peak at `threads`, measured before the rows (nn::measure_gemm_peak_gflops)
};

// Runs the rows in order and hands each to on_row; stops early when on_row returns false.
// Returns false if stopped.
bool run_train_benchmarks(const TrainBenchOptions& options, const std::function<bool(const TrainBenchRow&)>& on_row);

// The input of the PyTorch reference. With none of the SAC rows selected (bench/torch/denoise_torch.py, or
// tia_torch.py for model.kind = tia; metadata "model.family" and every loss term as "model.terms.<name>"): the
// configuration's networks before one model update and one policy update, the synthetic batch and the
// policy's start states, the parameters after both updates, and as metadata the resolved config (TOML),
// the noise stream's seed and our loss terms and gradient norms. With latent_sac_update or
// state_sac_update alone (bench/torch/sac_torch.py; metadata "case" = the row's name): the networks
// before and after one SAC update, its batch ("sac.signal" [L * B, F], "batch.actions" [L, B, A],
// "batch.rewards" [L, B]), and our SacTerms ("sac.q_loss", ...). Runs the updates exactly as
// run_train_benchmarks times them. With one of curl_update, dbc_update or pisac_update alone
// (bench/torch/pixel_torch.py; metadata "case" = the row's name): the networks before and after one update,
// its batch ("batch.pixels" [L, B, 3F, S, S] uint8, "batch.actions" [L, B, A], "batch.rewards" [L, B]; the
// crops, samples and pairings are drawn inside the update from the noise stream, whose seed is recorded)
// and every metric of the update as "pixel.<name>". DN_EINVAL when a SAC or pixel row is selected with
// another row.
void write_torch_case(const TrainBenchOptions& options, const std::string& path);

// Peak resident set (VmHWM) of this process in MiB, or 0 when /proc is not available.
double peak_rss_mb();
// Restart VmHWM at the current resident set (Linux clear_refs); false if not possible.
bool reset_peak_rss();

}  // namespace dn::bench
