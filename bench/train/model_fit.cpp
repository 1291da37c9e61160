// model_fit: train a fresh world model alone on the replay episodes of a run directory, and report how
// well it predicts rewards on held-out episodes (MSE against the held-out reward variance, the fraction
// of variance explained). Separates "the world model cannot see the reward" from "the policy cannot use
// it" when a run does not learn. --init starts from a trained run's world model instead (its config must
// have the same networks); with --updates 0 it only measures that model on RUN's episodes (for example
// another run's, whose targets it never saw).
//
//   model_fit RUN [--batch B] [--chunk L] [--updates N] [--eval-every K] [--holdout E] [--threads T] [--set k=v]...
//             [--init RUN_OR_CHECKPOINT] [--eval-run RUN2] [--dump DIR] [--region-env ID] [--autoencoder]
// On a video-background env every eval also prints the per-region reconstruction error (agent and scene
// pixels vs background, train/region_eval.h: the trainer's eval/region_mse/* on the same 100 frames);
// --dump DIR writes DIR/update-N.png at each eval: rows of observation | reconstruction | signal | noise.
// --eval-run holds out RUN2's episodes (all of them) instead of RUN's last E: for example random-action
// episodes (a run with train.prefill_steps = --steps), whose targets and states no policy chose.
// model.augment_shift of the config applies to the training batches, as in the trainer.
// --autoencoder trains the config's conv encoder and decoder alone (decoder(encoder(o)) on single replay
// frames, the world model's pixel loss, Adam and clip; no RSSM, sampling or KL) and prints the region
// errors (and with --dump, observation | reconstruction panels): can the conv nets learn the agent here?
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iterator>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "envs/registry.h"
#include "model/conv_nets.h"
#include "model/rssm_family.h"
#include "model/world_model.h"
#include "nn/adam.h"
#include "nn/modules.h"
#include "nn/ops.h"
#include "nn/tape.h"
#include "nn/threads.h"
#include "train/augment.h"
#include "train/checkpoint.h"
#include "train/config.h"
#include "train/region_eval.h"
#include "train/replay.h"
#include "train/run_env.h"
#include "train/trainer.h"

namespace fs = std::filesystem;
using namespace dn;

namespace {

struct Options {
  std::string run;
  int batch = 16, chunk = 32, updates = 2000, eval_every = 200, holdout = 3, threads = 2;
  std::vector<std::string> sets;
  std::string init;      // run or checkpoint whose world model to start from; empty: fresh weights
  std::string eval_run;  // run whose episodes are the held-out set; empty: RUN's last `holdout`
  bool open_loop = false;  // also measure r_x on x-prior rollouts (what the policy's imagination sees)
  std::string dump;        // directory for reconstruction panels at each eval; empty: none
  std::string region_env;  // env of the region set when RUN's env has no video background (its noiseless twin is scored)
  bool autoencoder = false;  // the world model's conv encoder and decoder alone, on single frames
};

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) throw std::runtime_error("missing value for " + a);
      return argv[++i];
    };
    if (a == "--batch") o.batch = std::stoi(next());
    else if (a == "--chunk") o.chunk = std::stoi(next());
    else if (a == "--updates") o.updates = std::stoi(next());
    else if (a == "--eval-every") o.eval_every = std::stoi(next());
    else if (a == "--holdout") o.holdout = std::stoi(next());
    else if (a == "--threads") o.threads = std::stoi(next());
    else if (a == "--set") o.sets.push_back(next());
    else if (a == "--init") o.init = next();
    else if (a == "--eval-run") o.eval_run = next();
    else if (a == "--open-loop") o.open_loop = true;
    else if (a == "--dump") o.dump = next();
    else if (a == "--region-env") o.region_env = next();
    else if (a == "--autoencoder") o.autoencoder = true;
    else if (o.run.empty() && a[0] != '-') o.run = a;
    else throw std::runtime_error("unknown argument " + a);
  }
  if (o.run.empty()) throw std::runtime_error("usage: model_fit RUN [--batch B] [--chunk L] [--updates N] ...");
  return o;
}

struct Split {
  train::ReplayBuffer buffer{1, 1, 1, 1};
  double reward_mean = 0, reward_var = 0;
};

int run(const Options& o) {
  train::Config config = train::Config::preset("paper");
  config.merge_toml_file((fs::path(o.run) / "config.toml").string());
  for (const auto& s : o.sets) config.set(s);
  config.validate();
  nn::set_num_threads(o.threads);
  auto env = train::make_run_env(train::run_settings(config), 1);
  const envs::EnvInfo info = env->info();
  auto load_all = [&](const std::string& run) {
    std::vector<train::ReplayBuffer::Episode> episodes;
    for (int64_t e = 0;; ++e) {
      const std::string path = train::episode_path(run, e);
      if (!fs::exists(path)) break;
      episodes.push_back(train::load_episode(path, info));
    }
    return episodes;
  };
  if (o.updates < 0 || o.eval_every < 1) throw std::runtime_error("--updates must be >= 0 and --eval-every >= 1");
  std::vector<train::ReplayBuffer::Episode> tr = load_all(o.run), te;
  if (!o.eval_run.empty()) {
    te = load_all(o.eval_run);
    if (tr.empty() || te.empty()) throw std::runtime_error("no episodes in " + (tr.empty() ? o.run : o.eval_run));
  } else {
    if (static_cast<int>(tr.size()) <= o.holdout) throw std::runtime_error("not enough episodes in " + o.run);
    te.assign(std::make_move_iterator(tr.end() - o.holdout), std::make_move_iterator(tr.end()));
    tr.resize(tr.size() - o.holdout);
  }
  Split train_split, test_split;
  train_split.buffer = train::ReplayBuffer(info.obs_height, info.obs_width, info.obs_channels, info.action_dim);
  test_split.buffer = train_split.buffer;
  for (auto* part : {&tr, &te}) {
    double s = 0, s2 = 0, n = 0;
    for (const auto& e : *part)
      for (size_t t = 1; t < e.rewards.size(); ++t) s += e.rewards[t], s2 += e.rewards[t] * e.rewards[t], n += 1;
    Split& sp = part == &tr ? train_split : test_split;
    sp.reward_mean = s / n;
    sp.reward_var = s2 / n - (s / n) * (s / n);
  }
  std::printf("episodes: %zu train (reward mean %.3f var %.3f), %zu held out (mean %.3f var %.3f)\n", tr.size(),
              train_split.reward_mean, train_split.reward_var, te.size(), test_split.reward_mean, test_split.reward_var);
  train_split.buffer.restore(std::move(tr));
  test_split.buffer.restore(std::move(te));

  train::Networks nets(config, info.action_dim, info.obs_height);
  // This diagnosis reads the rssm network's posteriors and x prior directly.
  const model::WorldModel& network = dynamic_cast<const model::RssmFamily&>(*nets.model).network();
  if (!o.init.empty()) {
    const std::string dir = train::resolve_checkpoint(o.init);
    train::read_checkpoint_weights(dir, nets);
    std::printf("initial weights: %s\n", dir.c_str());
  }
  // The trainer's region set (same seed derivation), so figures compare with eval/region_mse/*.
  // --region-env: a noiseless run scored on the twins of a video env's frames (the same agent pixels).
  train::Config region_config = config;
  if (!o.region_env.empty()) region_config.set("env.id=" + o.region_env);
  const bool region = train::has_region_eval(train::run_settings(region_config)), on_clean = !o.region_env.empty();
  const uint64_t region_seed = train::region_eval_seed(train::run_settings(config));
  const train::RegionSet region_set = region ? train::collect_region_set(train::run_settings(region_config), region_seed, 100) : train::RegionSet{};
  if (region)
    std::printf("region set: %lld frames of %s, foreground %.2f%% of the pixels%s\n", static_cast<long long>(region_set.steps),
                train::run_settings(region_config).env.id.c_str(),
                100.0 * std::count(region_set.foreground.begin(), region_set.foreground.end(), 1) / region_set.foreground.size(),
                on_clean ? " (scored on the noiseless twins)" : "");
  auto print_region = [&]() {
    if (!region) return;
    const analysis::RegionErrors e = train::region_errors(*nets.model, region_set, region_seed, on_clean);
    std::printf("  | region mse fg %.5f bg %.5f", e.foreground, e.background);
    if (e.signal_foreground) std::printf(" signal fg %.5f noise bg %.5f", *e.signal_foreground, *e.noise_background);
  };
  // DIR/update-N.png: 6 of the region frames, one row each, one column per panel.
  auto write_panels = [&](int update, const std::vector<const std::vector<uint8_t>*>& panels) {
    fs::create_directories(o.dump);
    const int S = info.obs_height;
    const int64_t n = region_set.steps;
    const int rows = 6, cols = static_cast<int>(panels.size());
    cv::Mat grid(rows * S, cols * S, CV_8UC3);
    for (int r = 0; r < rows; ++r) {
      const int64_t t = r * (n - 1) / (rows - 1);
      for (int c = 0; c < cols; ++c) {
        cv::Mat frame(S, S, CV_8UC3, const_cast<uint8_t*>(panels[c]->data()) + static_cast<size_t>(t) * S * S * 3);
        frame.copyTo(grid(cv::Rect(c * S, r * S, S, S)));
      }
    }
    cv::cvtColor(grid, grid, cv::COLOR_RGB2BGR);
    cv::resize(grid, grid, cv::Size(), 3, 3, cv::INTER_NEAREST);
    cv::imwrite((fs::path(o.dump) / ("update-" + std::to_string(update) + ".png")).string(), grid);
  };
  auto dump_panels = [&](int update) {
    if (o.dump.empty() || !region) return;
    const uint8_t* observed = (on_clean ? region_set.clean : region_set.frames).data();
    const analysis::SequenceDecodes d =
        analysis::decode_sequence(*nets.model, observed, region_set.actions.data(), region_set.steps, region_seed);
    const std::vector<uint8_t> blank(region_set.frames.size(), 0);  // Dreamer: no signal or noise panel
    write_panels(update, {on_clean ? &region_set.clean : &region_set.frames, &d.full, d.signal.empty() ? &blank : &d.signal,
                          d.noise.empty() ? &blank : &d.noise});
  };
  nn::Tape tape;
  tape.set_release_grads(true);
  Rng replay_rng(11), noise_rng(12), eval_rng(13);
  train::ReplayBatch rb;
  model::SequenceBatch batch;
  if (o.autoencoder) {
    if (!region) throw std::runtime_error("--autoencoder reports region errors only: RUN needs a video-background env");
    // decoder(encoder(o)) with the config's conv nets, the pixel loss of the world model (summed squared
    // error / 2 per frame), its Adam and clip: what the conv nets learn with no RSSM, sampling or KL.
    const model::FamilyConfig family = train::family_config(config, info.action_dim, info.obs_height);
    const model::WorldModelConfig& mc = family.network;
    Rng init(train::run_settings(config).train.seed);
    const model::Encoder encoder(mc.image_size, mc.cnn_depth, mc.embedding_size, init, mc.conv_style);
    const model::Decoder decoder(mc.image_size, mc.embedding_size, mc.decoder_hidden, mc.cnn_depth, init, 3, mc.conv_style);
    std::vector<nn::Parameter*> params = encoder.parameters();
    for (nn::Parameter* p : decoder.parameters()) params.push_back(p);
    nn::Adam opt(params, nn::AdamOptions{.lr = family.lr, .eps = family.adam_eps});
    const int S = info.obs_height;
    const int64_t n = region_set.steps;
    std::vector<float> images(static_cast<size_t>(n) * 3 * S * S);
    model::frames_to_model_input(region_set.frames.data(), n, S, images.data());
    auto evaluate = [&](int u) {
      tape.clear();
      const nn::Var out = decoder(encoder(tape.constant(nn::Shape{n, 3, S, S}, images)));
      std::vector<uint8_t> recon(region_set.frames.size());
      for (int64_t f = 0; f < n; ++f)
        for (int64_t p = 0; p < S * S; ++p)
          for (int ch = 0; ch < 3; ++ch) {
            const float v = std::round((out.data()[(f * 3 + ch) * S * S + p] + 0.5f) * 255.0f);
            recon[static_cast<size_t>((f * S * S + p) * 3 + ch)] = static_cast<uint8_t>(std::clamp(v, 0.0f, 255.0f));
          }
      // Scored as the trainer scores a world model's decodes (uint8, analysis::region_mse).
      const auto [fg, bg] = analysis::region_mse(recon.data(), region_set.frames.data(), region_set.foreground.data(), n * S * S);
      std::printf("update %5d  region mse fg %.5f bg %.5f  (autoencoder)\n", u, fg, bg);
      std::fflush(stdout);
      if (!o.dump.empty()) write_panels(u, {&region_set.frames, &recon});
    };
    evaluate(0);
    const double clip = family.grad_clip;
    for (int u = 1; u <= o.updates; ++u) {
      train_split.buffer.sample(o.batch, o.chunk, replay_rng, rb);
      train::to_model_batch(rb, S, batch);
      const int64_t frames = static_cast<int64_t>(batch.time) * batch.batch;
      tape.clear();
      opt.zero_grad();
      const nn::Var x = tape.constant(nn::Shape{frames, 3, S, S}, batch.images);
      tape.backward(nn::squared_distance(decoder(encoder(x)), x) * static_cast<float>(0.5 / frames));
      nn::clip_grad_norm(params, clip);
      opt.step();
      if (u % o.eval_every == 0 || u == o.updates) evaluate(u);
    }
    return 0;
  }
  const int S = info.obs_height;
  // Runs the posterior on `count` fixed batches of a split (the eval RNG restarts, so every eval sees the
  // same chunks) and hands each result to `use`.
  auto observe_eval_batches = [&](const train::ReplayBuffer& buffer, int count, auto&& use) {
    eval_rng.reseed(13);
    for (int k = 0; k < count; ++k) {
      buffer.sample(o.batch, o.chunk, eval_rng, rb);
      train::to_model_batch(rb, S, batch);
      tape.clear();
      use(network.observe(tape, batch, noise_rng));
    }
  };
  // (reward MSE of r_x + r_y, of r_x alone): the policy is trained on r_x only.
  auto reward_mse_on = [&](const train::ReplayBuffer& buffer) {
    std::pair<double, double> mse{0, 0};
    const int eval_batches = 4;
    observe_eval_batches(buffer, eval_batches, [&](const model::ObserveResult& r) {
      mse.first += r.terms.reward_mse / eval_batches;
      mse.second += r.terms.reward_x_mse / eval_batches;
    });
    return mse;
  };
  auto print_r2 = [](const char* what, std::pair<double, double> mse, double var) {
    std::printf("%s reward mse %.4f (R2 %.3f, r_x alone %.3f)", what, mse.first, 1 - mse.first / var, 1 - mse.second / var);
  };
  // Open loop: filter the first kWarmup steps of each chunk, then roll the x prior forward with the
  // recorded actions (as imagination does, with the policy's actions) and compare r_x with the rewards
  // k steps later. The policy learns only from these imagined rewards.
  auto open_loop_r2 = [&](const train::ReplayBuffer& buffer, const Split& split) {
    constexpr int kWarmup = 8;
    const std::vector<int> report = {0, 1, 2, 5, 10, 15, 20};
    const int horizon = std::min(o.chunk - 1 - kWarmup, report.back());
    std::vector<double> sq(static_cast<size_t>(horizon + 1), 0.0);
    const int eval_batches = 16, B = o.batch, A = info.action_dim;
    observe_eval_batches(buffer, eval_batches, [&](const model::ObserveResult& r) {
      nn::Var h = r.posteriors[kWarmup].hx, s = r.posteriors[kWarmup].sx;
      for (int j = 0; j <= horizon; ++j) {
        const int t = kWarmup + j;
        if (j > 0) {
          const float* a = batch.actions.data() + static_cast<size_t>(t) * B * A;  // a_{t-1}
          network.transition().imagine_step(h, s, tape.constant(nn::Shape{B, A}, std::vector<float>(a, a + B * A)), noise_rng);
        }
        const nn::Var predicted = network.reward_x(nn::concat({h, s}, 1));
        for (int b = 0; b < B; ++b) {
          const double e = predicted.data()[b] - batch.rewards[static_cast<size_t>(t) * B + b];
          sq[static_cast<size_t>(j)] += e * e / (eval_batches * B);
        }
      }
    });
    // R^2 against the split's reward variance over all steps (not per k).
    std::printf("  r_x R2 k steps after the last observed frame:");
    for (int j : report)
      if (j <= horizon) std::printf("  k=%d %.3f", j, 1 - sq[static_cast<size_t>(j)] / split.reward_var);
    std::printf("\n");
  };
  if (!o.init.empty()) {
    if (o.open_loop) {
      std::printf("open loop, train episodes:   ");
      open_loop_r2(train_split.buffer, train_split);
      std::printf("open loop, held-out episodes:");
      open_loop_r2(test_split.buffer, test_split);
    }
    std::printf("update     0  ");
    print_r2("train", reward_mse_on(train_split.buffer), train_split.reward_var);
    print_r2("  | held-out", reward_mse_on(test_split.buffer), test_split.reward_var);
    print_region();
    std::printf("\n");
    std::fflush(stdout);
    dump_panels(0);
  }
  const int augment_shift = train::run_settings(config).train.augment_shift;
  double reward_mse_sum = 0, obs_sum = 0, klx_sum = 0, kly_sum = 0, norm_sum = 0;
  int window = 0;
  for (int u = 1; u <= o.updates; ++u) {
    train_split.buffer.sample(o.batch, o.chunk, replay_rng, rb);
    train::random_shift_chunks(rb, info.obs_height, info.obs_width, info.obs_channels, augment_shift, replay_rng);
    train::to_model_batch(rb, S, batch);
    const model::ModelStep r = nets.model->step(tape, batch, noise_rng, true);
    auto term = [&](const char* name) {
      for (const auto& [n, v] : r.terms)
        if (n == name) return v;
      throw std::runtime_error(std::string("no term ") + name);
    };
    reward_mse_sum += term("mse/reward"), obs_sum += term("mse/obs"), klx_sum += term("loss/kl_x"), kly_sum += term("loss/kl_y");
    norm_sum += r.grad_norm;
    ++window;
    if (u % o.eval_every == 0 || u == o.updates) {
      std::printf("update %5d  train reward mse %.4f (R2 %.3f)  obs mse %.5f  kl_x %.2f kl_y %.2f  grad norm %.0f  |", u,
                  reward_mse_sum / window, 1 - reward_mse_sum / window / train_split.reward_var, obs_sum / window,
                  klx_sum / window, kly_sum / window, norm_sum / window);
      print_r2(" held-out", reward_mse_on(test_split.buffer), test_split.reward_var);
      print_region();
      std::printf("\n");
      std::fflush(stdout);
      dump_panels(u);
      reward_mse_sum = obs_sum = klx_sum = kly_sum = norm_sum = 0;
      window = 0;
    }
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(parse(argc, argv));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "model_fit: %s\n", e.what());
    return 1;
  }
}
