// region_fit: the issue-19 failure in miniature, a few minutes per setting. A small world model trained
// on synthetic 64x64 episodes: a gray wave pattern that drifts by itself each step (the "video"), a red
// square the actions move (the agent) and a green square fixed for the episode (the target). Their
// noiseless twins have a flat blue background (--clean trains and scores on those). Prints the
// per-region reconstruction error (analysis::region_errors) on 2 held-out episodes every --eval-every
// updates, beside the foreground error of the backdrop alone (the squares not drawn).
//
//   region_fit [--updates N] [--eval-every K] [--clean] [--alpha A] [--beta-y B] [--free-nats-x F]
//              [--lr L] [--depth D] [--embedding E] [--decoder-hidden H] [--kl-balance K] [--reward-scale R] [--seed S] [--episodes N] [--belief B] [--state Z]
//              [--autoencoder [--mask-decoder] [--elu]] [--backdrop wave|static|gray]
//              [--decoder-from-state | --encoder-probe] [--save-data FILE] [--no-y] [--bottleneck K [--expand H]]
// --autoencoder trains the conv encoder and decoder alone (decoder(encoder(o)), the same pixel loss, no
// RSSM, no latent noise, no KL): whether the conv nets themselves can learn the agent over the background;
// --elu gives the conv nets ELU activations (model.cnn_activation = elu; also without --autoencoder),
// --channel-norm a ChannelNorm before each hidden activation (model.cnn_norm = channel),
// --mask-decoder composes two images, --no-y drops the noise latent (Dreamer's single x), and
// --bottleneck K puts the posterior's shape into the autoencoder: Linear(E -> xb + yb), ELU (with
// --channel-norm a LayerNorm before it), Linear(-> K), the decoder on those K numbers (--expand H: one more
// Linear(K -> H) + ELU first). World-model runs also print the foreground error on 2 training episodes.
//
// Measured (README, "Noisy observations"): with --clean the squares appear after about 600 updates;
// with the wave they do not within 3000, whatever the KL weights, free nats, width or learning rate.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "analysis/region_error.h"
#include "core/rng.h"
#include "model/rssm_family.h"
#include "model/world_model.h"
#include "nn/adam.h"
#include "nn/modules.h"
#include "nn/ops.h"
#include "nn/tape.h"
#include "nn/threads.h"

using namespace dn;

namespace {

constexpr int S = 64, kSteps = 40, kSquare = 10;

struct Episode {
  std::vector<uint8_t> frames, clean;  // [kSteps, S, S, 3]
  std::vector<float> actions;          // [kSteps, 2], row t = a_{t-1}
  std::vector<float> rewards;          // [kSteps]
  std::vector<uint8_t> mask;           // [kSteps, S, S]: 1 on the squares
  std::vector<uint8_t> backdrop;       // the frames without the squares (the wave alone)
  std::vector<float> state;            // [kSteps, kState]: what generates the frame (see kState)
};

// The generating state of a frame, each in about [-1, 1]: the wave's phase (sin, cos) and frequencies,
// the agent square's and the target square's corners.
constexpr int kState = 8;

void square(std::vector<uint8_t>& img, size_t offset, int x0, int y0, int size, uint8_t r, uint8_t g, uint8_t b) {
  for (int y = y0; y < y0 + size; ++y)
    for (int x = x0; x < x0 + size; ++x) {
      uint8_t* p = img.data() + offset + 3 * (static_cast<size_t>(y) * S + x);
      p[0] = r, p[1] = g, p[2] = b;
    }
}

// The background behind the squares: a wave drifting by itself (the video), the same wave frozen in
// every frame and episode (a detailed static scene), or a uniform gray whose level drifts (no detail).
enum class Backdrop { Wave, Static, Gray };

Episode make_episode(Rng& rng, Backdrop backdrop) {
  Episode e;
  e.frames.resize(static_cast<size_t>(kSteps) * S * S * 3);
  e.clean.resize(e.frames.size());
  e.backdrop.resize(e.frames.size());
  e.actions.assign(static_cast<size_t>(kSteps) * 2, 0.0f);
  e.rewards.assign(kSteps, 0.0f);
  double ax = rng.uniform(0, S - kSquare), ay = rng.uniform(0, S - kSquare);
  const int tx = static_cast<int>(rng.below(S - 8)), ty = static_cast<int>(rng.below(S - 8));
  double kx = rng.uniform(0.1, 0.3), ky = rng.uniform(0.1, 0.3);
  double phase = rng.uniform(0, 6.28);
  if (backdrop == Backdrop::Static) kx = 0.2, ky = 0.15, phase = 1.0;
  for (int t = 0; t < kSteps; ++t) {
    if (t > 0) {
      const float a0 = static_cast<float>(rng.uniform(-1, 1)), a1 = static_cast<float>(rng.uniform(-1, 1));
      e.actions[static_cast<size_t>(2 * t)] = a0, e.actions[static_cast<size_t>(2 * t + 1)] = a1;
      ax = std::clamp(ax + 6.0 * a0, 0.0, double(S - kSquare));
      ay = std::clamp(ay + 6.0 * a1, 0.0, double(S - kSquare));
      const double drift = rng.uniform(0.2, 0.8);  // the background drifts whatever the agent does
      if (backdrop != Backdrop::Static) phase += drift;
    }
    const size_t off = static_cast<size_t>(t) * S * S * 3;
    for (int y = 0; y < S; ++y)
      for (int x = 0; x < S; ++x) {
        const uint8_t g = static_cast<uint8_t>(128 + 90 * std::sin(backdrop == Backdrop::Gray ? phase : kx * x + ky * y + phase));
        uint8_t* p = e.frames.data() + off + 3 * (static_cast<size_t>(y) * S + x);
        p[0] = p[1] = p[2] = g;
        uint8_t* w = e.backdrop.data() + off + 3 * (static_cast<size_t>(y) * S + x);
        w[0] = w[1] = w[2] = g;
        uint8_t* c = e.clean.data() + off + 3 * (static_cast<size_t>(y) * S + x);
        c[0] = 40, c[1] = 60, c[2] = 200;
      }
    for (auto* img : {&e.frames, &e.clean}) {
      square(*img, off, tx, ty, 8, 60, 220, 60);
      square(*img, off, static_cast<int>(ax), static_cast<int>(ay), kSquare, 230, 50, 40);
    }
    const float st[kState] = {static_cast<float>(std::sin(phase)), static_cast<float>(std::cos(phase)),
                              static_cast<float>(10 * kx - 2), static_cast<float>(10 * ky - 2),
                              static_cast<float>(ax / (S - kSquare) * 2 - 1), static_cast<float>(ay / (S - kSquare) * 2 - 1),
                              static_cast<float>(tx / (S - 8.0) * 2 - 1), static_cast<float>(ty / (S - 8.0) * 2 - 1)};
    e.state.insert(e.state.end(), st, st + kState);
    e.rewards[static_cast<size_t>(t)] = std::hypot(ax + 5 - tx - 4, ay + 5 - ty - 4) < 10 ? 1.0f : 0.0f;
  }
  e.mask = analysis::foreground_mask(e.frames.data(), e.clean.data(), static_cast<int64_t>(kSteps) * S * S);
  return e;
}

// Chunks of `length` steps from random episodes and starts, time-major, as the trainer's batches.
model::SequenceBatch sample(const std::vector<Episode>& episodes, int batch, int length, Rng& rng) {
  model::SequenceBatch b;
  b.time = length, b.batch = batch;
  b.images.resize(static_cast<size_t>(length) * batch * 3 * S * S);
  b.actions.resize(static_cast<size_t>(length) * batch * 2);
  b.rewards.resize(static_cast<size_t>(length) * batch);
  for (int i = 0; i < batch; ++i) {
    const Episode& e = episodes[rng.below(episodes.size())];
    const int start = static_cast<int>(rng.below(kSteps - length + 1));
    for (int t = 0; t < length; ++t) {
      const size_t row = static_cast<size_t>(t) * batch + i;
      model::frames_to_model_input(e.frames.data() + static_cast<size_t>(start + t) * S * S * 3, 1, S,
                                   b.images.data() + row * 3 * S * S);
      b.actions[2 * row] = t == 0 ? 0.0f : e.actions[static_cast<size_t>(2 * (start + t))];
      b.actions[2 * row + 1] = t == 0 ? 0.0f : e.actions[static_cast<size_t>(2 * (start + t) + 1)];
      b.rewards[row] = e.rewards[static_cast<size_t>(start + t)];
    }
  }
  return b;
}

// Foreground / background MSE of images [n, 3, S, S] (the model's scale) against uint8 HWC frames.
std::array<double, 2> region_mse(const float* images, const uint8_t* frames, const uint8_t* mask, int64_t n) {
  double sq[2] = {0, 0};
  int64_t count[2] = {0, 0};
  for (int64_t f = 0; f < n; ++f)
    for (int64_t p = 0; p < S * S; ++p) {
      const int region = mask[f * S * S + p] ? 0 : 1;
      for (int ch = 0; ch < 3; ++ch) {
        const double d = images[(f * 3 + ch) * S * S + p] - (frames[(f * S * S + p) * 3 + ch] / 255.0 - 0.5);
        sq[region] += d * d;
      }
      count[region] += 3;
    }
  return {sq[0] / count[0], sq[1] / count[1]};
}

int train_autoencoder(const model::WorldModelConfig& c, double lr, int updates, int eval_every,
                      const std::vector<Episode>& train, const std::vector<Episode>& test, Rng& init, Rng& batches,
                      bool mask_decoder, model::ConvStyle act, int64_t bottleneck, int64_t expand_width) {
  model::Encoder encoder(S, c.cnn_depth, c.embedding_size, init, act);
  // --bottleneck K: the posterior's shape between encoder and decoder, deterministic and without h:
  // Linear(E -> xb + yb), ELU, Linear(-> K), then the decoder on those K numbers.
  // Layers are built only when used: each draws from `init`, so unused ones would change the others' start.
  const int64_t hidden = c.sizes.x_belief + c.sizes.y_belief;
  std::unique_ptr<nn::Linear> squeeze_hidden, squeeze_out, expand;
  if (bottleneck > 0) {
    squeeze_hidden = std::make_unique<nn::Linear>(c.embedding_size, hidden, init);
    squeeze_out = std::make_unique<nn::Linear>(hidden, bottleneck, init);
  }
  nn::ChannelNorm squeeze_norm(hidden);  // with --channel-norm: a LayerNorm before its ELU, as DreamerV3's MLPs
  // --expand H: one more Linear(K -> H) + ELU before the decoder, widening the code again.
  if (bottleneck > 0 && expand_width > 0) expand = std::make_unique<nn::Linear>(bottleneck, expand_width, init);
  const int64_t code = bottleneck > 0 ? (expand_width > 0 ? expand_width : bottleneck) : c.embedding_size;
  model::Decoder conv_decoder(S, code, c.decoder_hidden, c.cnn_depth, init, mask_decoder ? 7 : 3, act);
  // --mask-decoder: 7 channels, a foreground and a background image composed by a sigmoid mask.
  auto decoder = [&](nn::Var features) {
    const nn::Var out = conv_decoder(features);
    if (!mask_decoder) return out;
    const nn::Var fg = nn::slice(out, 1, 0, 3), bg = nn::slice(out, 1, 3, 3), m = nn::sigmoid(nn::slice(out, 1, 6, 1));
    const nn::Var m3 = nn::concat({m, m, m}, 1);
    return bg + m3 * (fg - bg);
  };
  model::Decoder& decoder_params = conv_decoder;
  std::vector<nn::Parameter*> params = encoder.parameters();
  for (nn::Parameter* p : decoder_params.parameters()) params.push_back(p);
  // Only the layers the chosen path uses go to Adam.
  std::vector<const nn::Module*> extra;
  if (bottleneck > 0) extra = {squeeze_hidden.get(), squeeze_out.get()};
  if (bottleneck > 0 && act.channel_norm) extra.push_back(&squeeze_norm);
  if (expand) extra.push_back(expand.get());
  for (const nn::Module* m : extra)
    for (nn::Parameter* p : m->parameters()) params.push_back(p);
  auto reconstruct = [&](nn::Var x) {
    const nn::Var e = encoder(x);
    if (bottleneck <= 0) return decoder(e);
    const nn::Var h = act.channel_norm ? nn::elu(squeeze_norm((*squeeze_hidden)(e))) : (*squeeze_hidden)(e, nn::Activation::elu);
    const nn::Var k = (*squeeze_out)(h);
    return decoder(expand ? (*expand)(k, nn::Activation::elu) : k);
  };
  nn::Adam opt(params, nn::AdamOptions{.lr = lr, .eps = 1e-7});
  nn::Tape tape;
  std::vector<float> images(static_cast<size_t>(kSteps) * 3 * S * S);
  // Region errors on `episodes` (the held-out ones, and 2 training ones: memorised or learned?).
  auto errors_on = [&](const std::vector<Episode>& episodes, size_t count) {
    std::array<double, 2> e{0, 0};
    for (size_t i = 0; i < count; ++i) {
      const Episode& ep = episodes[i];
      model::frames_to_model_input(ep.frames.data(), kSteps, S, images.data());
      tape.clear();
      const nn::Var out = reconstruct(tape.constant(nn::Shape{kSteps, 3, S, S}, images));
      const auto r = region_mse(out.data(), ep.frames.data(), ep.mask.data(), kSteps);
      e[0] += r[0] / count, e[1] += r[1] / count;
    }
    return e;
  };
  auto evaluate = [&](int u) {
    const auto e = errors_on(test, test.size()), tr = errors_on(train, 2);
    std::printf("update %5d  fg %.4f  bg %.4f  (autoencoder; training episodes fg %.4f bg %.4f)\n", u, e[0], e[1], tr[0], tr[1]);
    std::fflush(stdout);
  };
  evaluate(0);
  for (int u = 1; u <= updates; ++u) {
    const model::SequenceBatch b = sample(train, 8, 10, batches);
    const int64_t n = b.time * b.batch;
    tape.clear();
    opt.zero_grad();
    const nn::Var x = tape.constant(nn::Shape{n, 3, S, S}, b.images);
    const nn::Var loss = nn::squared_distance(reconstruct(x), x) * static_cast<float>(0.5 / n);
    tape.backward(loss);
    nn::clip_grad_norm(params, 100.0);
    opt.step();
    if (u % eval_every == 0 || u == updates) evaluate(u);
  }
  return 0;
}

// Which half of the autoencoder stops? --decoder-from-state trains the conv decoder on the true generating
// state (no encoder: can it draw the squares where the state puts them?); --encoder-probe trains the conv
// encoder plus a Linear head to regress the squares' corners (no decoder: can it find them?). Prints the
// held-out foreground / background MSE, or the held-out R^2 of the four corners.
int train_half(const model::WorldModelConfig& c, double lr, int updates, int eval_every, const std::vector<Episode>& train,
               const std::vector<Episode>& test, Rng& init, Rng& batches, bool decoder_half, model::ConvStyle act) {
  model::Encoder encoder(S, c.cnn_depth, c.embedding_size, init, act);
  nn::Linear head(c.embedding_size, 4, init);
  model::Decoder decoder(S, kState, c.decoder_hidden, c.cnn_depth, init, 3, act);
  std::vector<nn::Parameter*> params = decoder_half ? decoder.parameters() : encoder.parameters();
  if (!decoder_half)
    for (nn::Parameter* p : head.parameters()) params.push_back(p);
  nn::Adam opt(params, nn::AdamOptions{.lr = lr, .eps = 1e-7});
  nn::Tape tape;
  // The squares' corners (state columns 4..7) of frames [n]: the probe's targets.
  auto corners = [](const float* state, int64_t n) {
    std::vector<float> out(static_cast<size_t>(n) * 4);
    for (int64_t f = 0; f < n; ++f)
      for (int k = 0; k < 4; ++k) out[static_cast<size_t>(4 * f + k)] = state[f * kState + 4 + k];
    return out;
  };
  std::vector<float> images(static_cast<size_t>(kSteps) * 3 * S * S);
  auto evaluate = [&](int u) {
    double fg = 0, bg = 0, sq = 0, var = 0;
    for (const Episode& e : test) {
      tape.clear();
      if (decoder_half) {
        const nn::Var out = decoder(tape.constant(nn::Shape{kSteps, kState}, e.state));
        const auto r = region_mse(out.data(), e.frames.data(), e.mask.data(), kSteps);
        fg += r[0] / test.size(), bg += r[1] / test.size();
      } else {
        model::frames_to_model_input(e.frames.data(), kSteps, S, images.data());
        const nn::Var out = head(encoder(tape.constant(nn::Shape{kSteps, 3, S, S}, images)));
        const std::vector<float> y = corners(e.state.data(), kSteps);
        for (size_t i = 0; i < y.size(); ++i) sq += (out.data()[i] - y[i]) * (out.data()[i] - y[i]), var += y[i] * y[i];
      }
    }
    if (decoder_half) std::printf("update %5d  fg %.4f  bg %.4f  (decoder from the true state)\n", u, fg, bg);
    else std::printf("update %5d  corner R^2 %.3f  (encoder probe; about 1 - MSE / 0.33)\n", u, 1 - sq / var);
    std::fflush(stdout);
  };
  evaluate(0);
  for (int u = 1; u <= updates; ++u) {
    // 80 random frames of random training episodes, with their states.
    std::vector<float> x(static_cast<size_t>(80) * 3 * S * S), st(static_cast<size_t>(80) * kState);
    for (int i = 0; i < 80; ++i) {
      const Episode& e = train[batches.below(train.size())];
      const size_t t = batches.below(kSteps);
      model::frames_to_model_input(e.frames.data() + t * S * S * 3, 1, S, x.data() + static_cast<size_t>(i) * 3 * S * S);
      std::copy_n(e.state.data() + t * kState, kState, st.data() + static_cast<size_t>(i) * kState);
    }
    tape.clear();
    opt.zero_grad();
    nn::Var loss;
    if (decoder_half) {
      const nn::Var target = tape.constant(nn::Shape{80, 3, S, S}, x);
      loss = nn::squared_distance(decoder(tape.constant(nn::Shape{80, kState}, st)), target) * static_cast<float>(0.5 / 80);
    } else {
      const nn::Var y = tape.constant(nn::Shape{80, 4}, corners(st.data(), 80));
      loss = nn::squared_distance(head(encoder(tape.constant(nn::Shape{80, 3, S, S}, x))), y) * static_cast<float>(1.0 / 80);
    }
    tape.backward(loss);
    nn::clip_grad_norm(params, 100.0);
    opt.step();
    if (u % eval_every == 0 || u == updates) evaluate(u);
  }
  return 0;
}

// --save-data FILE: the episodes for bench/train/region_fit_torch.py (the same nets in PyTorch): "RFD1",
// int32 train count, test count, steps, size, then every train episode's frames, every test episode's
// frames, then the test episodes' masks (uint8, HWC frames, [steps, S, S] masks).
int write_episodes(const std::string& path, const std::vector<Episode>& train, const std::vector<Episode>& test) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) {
    std::fprintf(stderr, "region_fit: cannot write %s\n", path.c_str());
    return 1;
  }
  const int32_t header[4] = {static_cast<int32_t>(train.size()), static_cast<int32_t>(test.size()), kSteps, S};
  bool ok = std::fwrite("RFD1", 1, 4, f) == 4 && std::fwrite(header, sizeof header, 1, f) == 1;
  for (const auto* set : {&train, &test})
    for (const Episode& e : *set) ok = ok && std::fwrite(e.frames.data(), 1, e.frames.size(), f) == e.frames.size();
  for (const Episode& e : test) ok = ok && std::fwrite(e.mask.data(), 1, e.mask.size(), f) == e.mask.size();
  ok = std::fclose(f) == 0 && ok;
  if (!ok) std::fprintf(stderr, "region_fit: writing %s failed\n", path.c_str());
  return ok ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  int updates = 1000, eval_every = 100, episodes = 24;
  int64_t bottleneck = 0, expand_width = 0;
  bool no_y = false, clean = false, autoencoder = false, mask_decoder = false, elu = false, channel_norm = false, decoder_from_state = false, encoder_probe = false;
  Backdrop backdrop = Backdrop::Wave;
  uint64_t seed = 5;
  std::string save_data;
  model::WorldModelConfig c;
  c.sizes = {32, 8, 32, 8, 0, 0, true};
  c.action_dim = 2;
  c.embedding_size = 64;
  c.cnn_depth = 8;
  c.decoder_hidden = 64;
  c.reward_hidden = 32;
  c.kl.beta_y = 0.25;  // the paper's beta for reacher with a video background
  double lr = 6e-4;
  try {
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      auto next = [&]() -> double {
        if (i + 1 >= argc) throw std::runtime_error("missing value for " + a);
        return std::stod(argv[++i]);
      };
      if (a == "--updates") updates = static_cast<int>(next());
      else if (a == "--eval-every") eval_every = static_cast<int>(next());
      else if (a == "--clean") clean = true;
      else if (a == "--autoencoder") autoencoder = true;
      else if (a == "--mask-decoder") mask_decoder = true;
      else if (a == "--elu") elu = true;
      else if (a == "--channel-norm") channel_norm = true;
      else if (a == "--decoder-from-state") decoder_from_state = true;
      else if (a == "--encoder-probe") encoder_probe = true;
      else if (a == "--backdrop") {
        const std::string v = i + 1 < argc ? argv[++i] : "";
        if (v == "wave") backdrop = Backdrop::Wave;
        else if (v == "static") backdrop = Backdrop::Static;
        else if (v == "gray") backdrop = Backdrop::Gray;
        else throw std::runtime_error("--backdrop is wave, static or gray");
      }
      else if (a == "--alpha") c.kl.alpha = next();
      else if (a == "--beta-y") c.kl.beta_y = next();
      else if (a == "--free-nats-x") c.kl.free_nats_x = next();
      else if (a == "--lr") lr = next();
      else if (a == "--depth") c.cnn_depth = static_cast<int64_t>(next());
      else if (a == "--decoder-hidden") c.decoder_hidden = static_cast<int64_t>(next());
      else if (a == "--embedding") c.embedding_size = static_cast<int64_t>(next());
      else if (a == "--kl-balance") c.kl.balance = next();
      else if (a == "--reward-scale") c.reward_scale = static_cast<float>(next());
      else if (a == "--seed") seed = static_cast<uint64_t>(next());
      else if (a == "--belief") c.sizes.x_belief = c.sizes.y_belief = static_cast<int64_t>(next());
      else if (a == "--state") c.sizes.x_state = c.sizes.y_state = static_cast<int64_t>(next());
      else if (a == "--episodes") episodes = static_cast<int>(next());
      else if (a == "--no-y") no_y = true;
      else if (a == "--bottleneck") bottleneck = static_cast<int64_t>(next());
      else if (a == "--expand") expand_width = static_cast<int64_t>(next());
      else if (a == "--save-data") save_data = i + 1 < argc ? argv[++i] : throw std::runtime_error("missing value for --save-data");
      else throw std::runtime_error("unknown argument " + a);
    }
    if (updates < 1 || eval_every < 1 || episodes < 1) throw std::runtime_error("--updates, --eval-every and --episodes must be >= 1");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "region_fit: %s\n", e.what());
    return 1;
  }
  nn::set_num_threads(1);
  Rng data(seed);
  std::vector<Episode> train, test;
  for (int i = 0; i < episodes; ++i) train.push_back(make_episode(data, backdrop));
  for (int i = 0; i < 2; ++i) test.push_back(make_episode(data, backdrop));
  if (clean)
    for (auto* set : {&train, &test})
      for (auto& e : *set) {
        e.frames = e.clean;  // the masks stay those of the squares
        for (size_t p = 0; p < e.mask.size(); ++p) e.backdrop[3 * p] = 40, e.backdrop[3 * p + 1] = 60, e.backdrop[3 * p + 2] = 200;
      }

  if (!save_data.empty()) return write_episodes(save_data, train, test);
  Rng init(seed + 1), noise(seed + 2), batches(seed + 3);
  if (no_y) c.sizes.y_belief = c.sizes.y_state = 0;  // x only: Dreamer's single latent
  if (elu) c.conv_style.activation = model::ConvActivation::elu;
  c.conv_style.channel_norm = channel_norm;
  if (decoder_from_state || encoder_probe)
    return train_half(c, lr, updates, eval_every, train, test, init, batches, decoder_from_state, c.conv_style);
  if (autoencoder) return train_autoencoder(c, lr, updates, eval_every, train, test, init, batches, mask_decoder, c.conv_style, bottleneck, expand_width);
  // The rssm family for the analyses' decodes; its network trained here with an Adam of this lr.
  const model::RssmFamily family(model::FamilyConfig{.kind = "denoised", .network = c}, init);
  const model::WorldModel& m = family.network();
  nn::Adam opt(m.parameters(), nn::AdamOptions{.lr = lr, .eps = 1e-7});
  nn::Tape tape;
  // The foreground error on the first two training episodes: fitting them without generalising, or not at all.
  auto training_fg = [&]() {
    double fg = 0;
    for (size_t i = 0; i < 2; ++i)
      fg += analysis::region_errors(family, train[i].frames.data(), train[i].mask.data(), train[i].actions.data(), kSteps, 1).foreground / 2;
    return fg;
  };
  // Held-out foreground and background error, and the foreground error of the backdrop alone: what a
  // model that draws the background over the squares scores there.
  auto scores = [&]() {
    double fg = 0, bg = 0, backdrop_fg = 0;
    for (const Episode& e : test) {
      const analysis::RegionErrors r = analysis::region_errors(family, e.frames.data(), e.mask.data(), e.actions.data(), kSteps, 1);
      fg += r.foreground / test.size(), bg += r.background / test.size();
      double sq = 0;
      int64_t n = 0;
      for (size_t p = 0; p < e.mask.size(); ++p)
        if (e.mask[p])
          for (int ch = 0; ch < 3; ++ch) {
            const double d = (e.frames[3 * p + ch] - e.backdrop[3 * p + ch]) / 255.0;
            sq += d * d, ++n;
          }
      backdrop_fg += sq / n / test.size();
    }
    return std::array<double, 3>{fg, bg, backdrop_fg};
  };
  const auto before = scores();
  std::printf("update     0  fg %.4f  bg %.4f  (backdrop fg %.4f)\n", before[0], before[1], before[2]);
  for (int u = 1; u <= updates; ++u) {
    const model::SequenceBatch b = sample(train, 8, 10, batches);
    tape.clear();
    opt.zero_grad();
    const model::ObserveResult r = m.observe(tape, b, noise);
    tape.backward(r.loss);
    nn::clip_grad_norm(m.parameters(), 100.0);
    opt.step();
    if (u % eval_every == 0 || u == updates) {
      const auto s = scores();
      std::printf("update %5d  fg %.4f  bg %.4f  (backdrop fg %.4f)  kl_x %.2f kl_y %.2f  training episodes fg %.4f\n", u, s[0],
                  s[1], s[2], r.terms.kl_x, r.terms.kl_y, training_fg());
      std::fflush(stdout);
    }
  }
  return 0;
}
