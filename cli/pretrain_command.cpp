// denoise pretrain: a pretrained image encoder for the joint-position regression (paper §5.1, its
// contrastive row): the Alignment + Uniformity loss on frames collected like the regression's training
// sets, written as an encoder run that `denoise regress --encoder DIR` fine-tunes.
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "cli/commands.h"
#include "cli/common.h"

namespace dn::cli {
namespace {

struct PretrainOptions {
  std::string method = "align_uniform", env_id = "desk_tv_green_hue_noisy", out, preset = "paper";
  int64_t samples = 10000, steps = 1000, log_every = 50;
  int batch = 128, frame_stride = 5, threads = 1;
  double lr = -1, momentum = 0.9, weight_decay = 1e-4;
  uint64_t seed = 0;
};

struct Progress {
  int64_t last_frames = -1;
};

int32_t on_progress(const dn_pretrain_progress* p, void* user) {
  auto& state = *static_cast<Progress*>(user);
  if (p->phase == DN_PRETRAIN_COLLECT) {
    if (p->frames == p->frames_total || state.last_frames < 0 || (p->frames - state.last_frames) * 10 >= p->frames_total) {
      std::fprintf(stderr, "collecting frames: %lld / %lld\n", static_cast<long long>(p->frames),
                   static_cast<long long>(p->frames_total));
      state.last_frames = p->frames;
    }
    return 0;
  }
  std::printf("%8lld / %lld  loss %8.4f  align %7.4f  uniform %8.4f  lr %.3g\n", static_cast<long long>(p->step),
              static_cast<long long>(p->steps_total), p->loss, p->align, p->uniform, p->lr);
  std::fflush(stdout);
  return 0;
}

void run_pretrain(const PretrainOptions& o) {
  dn_pretrain_params p;
  dn_pretrain_params_init(&p);
  p.method = o.method.c_str();
  p.env_id = o.env_id.c_str();
  p.out_dir = o.out.c_str();
  p.preset = o.preset.c_str();
  p.samples = o.samples;
  p.frame_stride = o.frame_stride;
  p.batch = o.batch;
  p.steps = o.steps;
  p.lr = o.lr;
  p.momentum = o.momentum;
  p.weight_decay = o.weight_decay;
  p.log_every = o.log_every;
  p.seed = o.seed;
  p.threads = o.threads;
  std::printf("pretrain %s on %s: %lld frames, %lld steps of batch %d, preset %s encoder, seed %llu -> %s\n",
              o.method.c_str(), o.env_id.c_str(), static_cast<long long>(o.samples), static_cast<long long>(o.steps),
              o.batch, o.preset.c_str(), static_cast<unsigned long long>(o.seed), o.out.c_str());
  std::fflush(stdout);
  Progress progress;
  dn_pretrain_result r = DN_PRETRAIN_RESULT_INIT;
  check(dn_pretrain_run(&p, on_progress, &progress, &r, nullptr, nullptr, nullptr, nullptr, 0));
  std::printf("final: loss %.4f (align %.4f, uniform %.4f); encoder %lld + projection %lld parameters "
              "(%dx%d frames, conv depth %lld, embedding %lld); lr %.3g; collection %.1f s, training %.1f s\n",
              r.final_loss, r.final_align, r.final_uniform, static_cast<long long>(r.encoder_parameters),
              static_cast<long long>(r.projection_parameters), r.image_size, r.image_size,
              static_cast<long long>(r.cnn_depth), static_cast<long long>(r.embedding_size), r.lr, r.collect_seconds,
              r.train_seconds);
  std::printf("wrote %s/encoder.safetensors and %s/pretrain.json; use it with: denoise regress --env %s --encoder %s ...\n",
              o.out.c_str(), o.out.c_str(), o.env_id.c_str(), o.out.c_str());
}

}  // namespace

void add_pretrain_command(CLI::App& app) {
  auto o = std::make_shared<PretrainOptions>();
  auto* cmd = app.add_subcommand(
      "pretrain", "Pretrain an image encoder for `denoise regress` (paper Fig. 5's contrastive row: Alignment + Uniformity)");
  cmd->add_option("--method", o->method, "Pretraining method")->check(CLI::IsMember({"align_uniform"}))->capture_default_str();
  cmd->add_option("--env", o->env_id, "Env id whose frames are collected (by the regression's random policies)")
      ->capture_default_str();
  cmd->add_option("--out", o->out, "Directory of the encoder run (must not hold one already)")->required();
  cmd->add_option("--preset", o->preset, "The encoder's sizes: this preset's world-model conv encoder for the env")
      ->check(CLI::IsMember({"paper", "quick", "debug"}))
      ->capture_default_str();
  cmd->add_option("--samples", o->samples, "Frames collected (the paper: 1000000)")
      ->check(CLI::Range(int64_t{2}, int64_t{100000000}))
      ->capture_default_str();
  cmd->add_option("--frame-stride", o->frame_stride, "Keep every n-th frame of an episode")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  cmd->add_option("--steps", o->steps, "SGD steps")->check(CLI::Range(int64_t{1}, int64_t{1} << 40))->capture_default_str();
  cmd->add_option("--batch", o->batch, "Frames per minibatch, two views each (the recipe: 768)")
      ->check(CLI::Range(2, 100000))
      ->capture_default_str();
  cmd->add_option("--lr", o->lr, "SGD learning rate (default: 0.12 x batch / 256)")->check(CLI::PositiveNumber);
  cmd->add_option("--momentum", o->momentum, "SGD momentum")->check(CLI::Range(0.0, 0.999999))->capture_default_str();
  cmd->add_option("--weight-decay", o->weight_decay, "SGD L2 weight decay")->check(CLI::NonNegativeNumber)->capture_default_str();
  cmd->add_option("--log-every", o->log_every, "Print the mean loss terms every n steps")
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 40))
      ->capture_default_str();
  cmd->add_option("--seed", o->seed, "Seed of the data, the initialisation, the minibatches and the views")->capture_default_str();
  cmd->add_option("--threads", o->threads, "Worker threads of the training (collection uses one)")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  cmd->callback([o] { run_pretrain(*o); });
}

}  // namespace dn::cli
