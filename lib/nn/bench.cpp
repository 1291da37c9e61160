#include "nn/bench.h"

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <functional>

#include "core/rng.h"
#include "nn/distributions.h"
#include "nn/flops.h"
#include "nn/gemm.h"
#include "nn/modules.h"
#include "nn/threads.h"

namespace dn::nn {

Timing time_runs(int repeats, const std::function<void()>& run) {
  const double before = gemm_flops();
  run();
  const double flops = gemm_flops() - before;
  run();
  std::vector<double> ms;
  for (int i = 0; i < std::max(1, repeats); ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    run();
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(ms.begin(), ms.end());
  return Timing{ms[ms.size() / 2], ms.front(), static_cast<int>(ms.size()), flops};
}

namespace {

BenchRow make_row(const char* name, int64_t frames, int threads, const Timing& t) {
  BenchRow row;
  row.name = name;
  row.frames = frames;
  row.threads = threads;
  row.ms = t.median;
  row.flops = t.flops;
  row.gflops = t.flops / t.median * 1e-6;
  row.repeats = t.repeats;
  row.ms_min = t.min;
  return row;
}

Tensor random_tensor(const Shape& shape, Rng& rng, double lo, double hi) {
  Tensor t(shape);
  for (float& v : t.span()) v = static_cast<float>(rng.uniform(lo, hi));
  return t;
}

// The networks of torch_ref/encdec.py.
struct EncoderDecoder : Module {
  explicit EncoderDecoder(Rng& rng)
      : conv0(3, 32, 4, 2, rng), conv1(32, 64, 4, 2, rng), conv2(64, 128, 4, 2, rng), conv3(128, 256, 4, 2, rng),
        enc_fc(1024, 1024, rng), dec_fc(280, 1024, rng), deconv0(1024, 128, 5, 2, rng), deconv1(128, 64, 5, 2, rng),
        deconv2(64, 32, 6, 2, rng), deconv3(32, 3, 6, 2, rng) {
    register_module("conv0", conv0);
    register_module("conv1", conv1);
    register_module("conv2", conv2);
    register_module("conv3", conv3);
    register_module("enc_fc", enc_fc);
    register_module("dec_fc", dec_fc);
    register_module("deconv0", deconv0);
    register_module("deconv1", deconv1);
    register_module("deconv2", deconv2);
    register_module("deconv3", deconv3);
  }
  Conv2d conv0, conv1, conv2, conv3;
  Linear enc_fc, dec_fc;
  ConvTranspose2d deconv0, deconv1, deconv2, deconv3;

  Var loss(Var obs, Var feat) const {
    const int64_t n = obs.shape()[0];
    Var e = conv0(obs, Activation::relu);
    e = conv3(conv2(conv1(e, Activation::relu), Activation::relu), Activation::relu);
    e = enc_fc(reshape(e, Shape{n, 1024}));
    Var d = reshape(relu(dec_fc(feat)), Shape{n, 1024, 1, 1});
    d = deconv2(deconv1(deconv0(d, Activation::relu), Activation::relu), Activation::relu);
    const Var rec = deconv3(d);
    return sum(square(rec - obs)) * (0.5f / static_cast<float>(n)) + mean(square(e));
  }
};

// x/y priors, joint posterior, KL and reward head in the sizes of algorithm.md §0-1 (A = 6).
struct SequenceModel : Module {
  explicit SequenceModel(Rng& rng)
      : x_in(20 + 6, 120, rng), x_gru(120, 120, rng), x_out(120, {120}, 40, rng), y_in(20, 120, rng),
        y_gru(120, 120, rng), y_out(120, {120}, 40, rng), post(120 + 120 + 1024, {240}, 80, rng),
        reward(140, {400, 400}, 1, rng) {
    register_module("x_in", x_in);
    register_module("x_gru", x_gru);
    register_module("x_out", x_out);
    register_module("y_in", y_in);
    register_module("y_gru", y_gru);
    register_module("y_out", y_out);
    register_module("post", post);
    register_module("reward", reward);
  }
  Linear x_in;
  GRUCell x_gru;
  MLP x_out;
  Linear y_in;
  GRUCell y_gru;
  MLP y_out;
  MLP post;
  MLP reward;

  Var loss(Tape& t, const Tensor& embeds, const Tensor& actions, int64_t batch, int64_t length, Rng& rng) const {
    Var hx = t.full(Shape{batch, 120}, 0.0f), hy = hx;
    Var sx = t.full(Shape{batch, 20}, 0.0f), sy = sx;
    const Var e_all = t.constant(embeds), a_all = t.constant(actions);
    std::vector<Var> kls, features;
    for (int64_t step = 0; step < length; ++step) {
      hx = x_gru(elu(x_in(concat({sx, select(a_all, 0, step)}, 1))), hx);
      hy = y_gru(elu(y_in(sy)), hy);
      const auto px = chunk(x_out(hx), 2, 1), py = chunk(y_out(hy), 2, 1);
      const Var q = post(concat({hx, hy, select(e_all, 0, step)}, 1));
      const auto halves = chunk(q, 2, 1);
      const auto mu = chunk(halves[0], 2, 1), rho = chunk(halves[1], 2, 1);
      const Var sigma_qx = softplus(rho[0]) + 0.1f, sigma_qy = softplus(rho[1]) + 0.1f;
      sx = normal_rsample(mu[0], sigma_qx, rng);
      sy = normal_rsample(mu[1], sigma_qy, rng);
      kls.push_back(normal_kl_sum(mu[0], sigma_qx, px[0], softplus(px[1]) + 0.1f) +
                    normal_kl_sum(mu[1], sigma_qy, py[0], softplus(py[1]) + 0.1f));
      features.push_back(concat({hx, sx}, 1));
    }
    const Var r = reward(reshape(stack(features), Shape{batch * length, 140}));
    return mean(clamp_min(stack(kls), 3.0f)) + mean(square(r));
  }
};

}  // namespace

bool run_nn_benchmarks(const BenchOptions& options, const std::function<bool(const BenchRow&)>& on_row_in) {
  const double peak = measure_gemm_peak_gflops(options.threads);
  const auto on_row = [&](BenchRow row) {
    row.peak_gflops = peak;
    return on_row_in(row);
  };
  set_num_threads(options.threads);
  Rng rng(derive_seed(0, 1));

  Tape tape;
  if (options.encoder_decoder) {
    EncoderDecoder net(rng);
    for (const int64_t frames : options.encoder_decoder_frames) {
      const Tensor obs = random_tensor(Shape{frames, 3, 64, 64}, rng, -0.5, 0.5);
      const Tensor feat = random_tensor(Shape{frames, 280}, rng, -1.0, 1.0);
      const Timing t = time_runs(options.repeats, [&] {
        for (Parameter* p : net.parameters()) p->grad.fill(0.0f);
        tape.clear();
        tape.backward(net.loss(tape.constant(obs), tape.constant(feat)));
      });
      if (!on_row(make_row("encoder_decoder_fwd_bwd", frames, options.threads, t)))
        return false;
    }
  }

  if (options.gru_mlp) {
    SequenceModel model(rng);
    const int64_t b = options.sequence_batch, l = options.sequence_length;
    const Tensor embeds = random_tensor(Shape{l, b, 1024}, rng, -1.0, 1.0);
    const Tensor actions = random_tensor(Shape{l, b, 6}, rng, -1.0, 1.0);
    Rng noise(derive_seed(0, 2));
    const Timing t = time_runs(options.repeats, [&] {
      for (Parameter* p : model.parameters()) p->grad.fill(0.0f);
      tape.clear();
      tape.backward(model.loss(tape, embeds, actions, b, l, noise));
    });
    if (!on_row(make_row("gru_mlp_fwd_bwd", b * l, options.threads, t))) return false;
  }

  if (options.matmul) {
    const int n = 1024;
    const Eigen::MatrixXf a = Eigen::MatrixXf::Random(n, n), b = Eigen::MatrixXf::Random(n, n);
    Eigen::MatrixXf c(n, n);
    const Timing t = time_runs(options.repeats, [&] { gemm(false, false, n, n, n, 1.0f, a.data(), n, b.data(), n, 0.0f, c.data(), n); });
    if (!on_row(make_row("matmul_1024", 0, options.threads, t))) return false;
  }
  return true;
}

double measure_gemm_peak_gflops(int threads, int repeats) {
  set_num_threads(threads);
  double best = 0.0;
  for (const int n : {1024, 2048}) {
    const Eigen::MatrixXf a = Eigen::MatrixXf::Random(n, n), b = Eigen::MatrixXf::Random(n, n);
    Eigen::MatrixXf c(n, n);
    // The GEMM the ops run (nn::gemm: oneDNN's sgemm, or Eigen's without it).
    const Timing t = time_runs(repeats, [&] { gemm(false, false, n, n, n, 1.0f, a.data(), n, b.data(), n, 0.0f, c.data(), n); });
    best = std::max(best, 2.0 * n * n * n / t.min * 1e-6);
  }
  return best;
}

std::string cpu_model() {
  std::FILE* f = std::fopen("/proc/cpuinfo", "r");
  if (!f) return "";
  char line[512];
  std::string model;
  while (std::fgets(line, sizeof line, f))
    if (std::strncmp(line, "model name", 10) == 0) {
      const char* colon = std::strchr(line, ':');
      if (colon) model = colon + 1;
      break;
    }
  std::fclose(f);
  while (!model.empty() && (model.front() == ' ' || model.front() == '\t')) model.erase(model.begin());
  while (!model.empty() && (model.back() == '\n' || model.back() == ' ')) model.pop_back();
  return model;
}

std::vector<BenchRow> run_nn_benchmarks(const BenchOptions& options) {
  std::vector<BenchRow> rows;
  run_nn_benchmarks(options, [&](const BenchRow& row) {
    rows.push_back(row);
    return true;
  });
  return rows;
}

std::string bench_row_json(const BenchRow& row) {
  char buf[320];
  std::snprintf(buf, sizeof buf,
                "{\"name\": \"%s\", \"frames\": %lld, \"threads\": %d, \"ms\": %.3f, \"gflops\": %.2f, "
                "\"ms_min\": %.3f, \"repeats\": %d, \"flops\": %.6g}",
                row.name.c_str(), static_cast<long long>(row.frames), row.threads, row.ms, row.gflops, row.ms_min,
                row.repeats, row.flops);
  return buf;
}

}  // namespace dn::nn
