// denoise bench: timing of environments (single-threaded), of the network engine and of one training
// iteration, optionally side by side with the PyTorch reference (bench/torch, bench/nn) run interleaved with ours.
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "cli/commands.h"
#include "cli/common.h"

namespace dn::cli {
namespace {

struct EnvBenchOptions {
  std::vector<std::string> env_ids{"reacher_easy"};
  int steps = 2000;
  int repeats = 5;
  uint64_t seed = 0;
  bool json = false;
};

// One timed configuration: an env stepped with random actions, rendering each observation or not.
struct EnvRun {
  std::unique_ptr<Env> env;
  std::vector<uint8_t> obs;
  bool pixels;
  UniformActions actions;
  std::vector<double> rates;

  EnvRun(const std::string& id, uint64_t seed, bool with_pixels)
      : env(std::make_unique<Env>(id, seed)), obs(env->obs_size()), pixels(with_pixels), actions(seed) {
    check(dn_env_reset(env->get(), obs_ptr(), obs_size()));
  }
  uint8_t* obs_ptr() { return pixels ? obs.data() : nullptr; }
  size_t obs_size() const { return pixels ? obs.size() : 0; }

  // Agent steps per second over `steps` steps, resetting at episode ends.
  double time(int steps) {
    std::vector<float> action(env->info().action_dim);
    dn_step_result result = DN_STEP_RESULT_INIT;
    const auto start = std::chrono::steady_clock::now();
    for (int i = 0; i < steps; ++i) {
      actions.fill(action);
      check(dn_env_step(env->get(), action.data(), action.size(), obs_ptr(), obs_size(), &result));
      if (result.truncated || result.terminated) check(dn_env_reset(env->get(), obs_ptr(), obs_size()));
    }
    return steps / std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  double median() {
    std::sort(rates.begin(), rates.end());
    return rates[rates.size() / 2];
  }
};

// Each env is measured physics-only and with pixels. Timed runs of all configurations are interleaved
// (so machine noise hits them alike) after one warm-up run each; medians are reported. The first env is
// the baseline of the pixel-step cost ratios, so `--env reacher_easy,reacher_easy_video_background`
// shows a distractor's overhead.
void run_env_bench(const EnvBenchOptions& o) {
  std::vector<EnvRun> runs;
  for (const auto& id : o.env_ids) {
    runs.emplace_back(id, o.seed, false);
    runs.emplace_back(id, o.seed, true);
  }
  for (int repeat = 0; repeat <= o.repeats; ++repeat)
    for (auto& run : runs) {
      const double rate = run.time(o.steps);
      if (repeat > 0) run.rates.push_back(rate);
    }
  const double baseline_pixels = runs[1].median();
  for (size_t i = 0; i < o.env_ids.size(); ++i) {
    const std::string& id = o.env_ids[i];
    const double physics = runs[2 * i].median(), pixels = runs[2 * i + 1].median();
    // Rendering (and distractor) cost per agent step, from the two rates measured in this process.
    const double render_ms = 1000.0 * (1.0 / pixels - 1.0 / physics);
    const double cost_vs_baseline = baseline_pixels / pixels;
    if (o.json) {
      for (const auto& [mode, rate] : {std::pair{"physics", physics}, std::pair{"pixels", pixels}})
        std::printf("{\"bench\": \"env\", \"env\": \"%s\", \"mode\": \"%s\", \"steps_per_s\": %.1f, \"threads\": 1, "
                    "\"steps\": %d, \"repeats\": %d}\n",
                    json_escape(id).c_str(), mode, rate, o.steps, o.repeats);
      std::printf("{\"bench\": \"env\", \"env\": \"%s\", \"mode\": \"ratio\", \"pixels_over_physics\": %.4f, "
                  "\"render_ms_per_step\": %.4f, \"pixel_step_cost_vs_baseline\": %.4f, \"baseline\": \"%s\"}\n",
                  json_escape(id).c_str(), pixels / physics, render_ms, cost_vs_baseline,
                  json_escape(o.env_ids.front()).c_str());
    } else {
      std::printf("env %s, single-threaded, median of %d runs of %d agent steps (random actions)\n", id.c_str(),
                  o.repeats, o.steps);
      std::printf("  physics only      : %10.1f agent steps/s\n", physics);
      std::printf("  physics + pixels  : %10.1f agent steps/s  (%.3f ms render per step)\n", pixels, render_ms);
      if (i > 0) std::printf("  pixel step cost   : %10.3fx of %s\n", cost_vs_baseline, o.env_ids.front().c_str());
    }
  }
}

// ---- shared by `bench nn` and `bench train` ----

double median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// The number after "key": in a one-line JSON object, or NaN.
double json_number(const std::string& line, const std::string& key) {
  const auto at = line.find("\"" + key + "\":");
  if (at == std::string::npos) return std::nan("");
  return std::strtod(line.c_str() + at + key.size() + 3, nullptr);
}

// Runs a shell command and returns its stdout; throws with the command on a non-zero exit.
std::string run_command(const std::string& command) {
  std::FILE* pipe = popen(command.c_str(), "r");
  if (!pipe) throw CliError("cannot run: " + command);
  std::string out;
  std::array<char, 4096> buf{};
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), pipe)) > 0) out.append(buf.data(), n);
  const int rc = pclose(pipe);
  if (rc != 0) {
    // The child's own message (its last lines) says what went wrong; the command says where.
    std::string tail = out.size() > 2000 ? out.substr(out.size() - 2000) : out;
    while (!tail.empty() && (tail.back() == '\n' || tail.back() == ' ')) tail.pop_back();
    throw CliError("command failed (exit " + std::to_string(WIFEXITED(rc) ? WEXITSTATUS(rc) : rc) + "): " + command +
                   (tail.empty() ? "" : "\n" + tail));
  }
  return out;
}

// The last line of `out` that contains `marker`.
std::string last_line_with(const std::string& out, const std::string& marker, const std::string& what) {
  std::istringstream in(out);
  std::string line, found;
  while (std::getline(in, line))
    if (line.find(marker) != std::string::npos) found = line;
  if (found.empty()) throw CliError(what + " printed no result line");
  return found;
}

std::string shell_quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

// The directory of this executable (from /proc/self/exe).
std::string executable_dir() {
  std::array<char, 4096> self{};
  const ssize_t n = readlink("/proc/self/exe", self.data(), self.size() - 1);
  if (n <= 0) throw CliError("cannot find this executable (/proc/self/exe)");
  std::string path(self.data(), static_cast<size_t>(n));
  return path.substr(0, path.find_last_of('/'));
}

// How the PyTorch reference is run: Debian's python3-torch with OpenBLAS, `threads` threads. The scripts
// (bench/torch/denoise_torch.py, sac_torch.py, tia_torch.py, pixel_torch.py, bench/nn/encdec_torch.py,
// bench/nn/gru_mlp.py) sit in share/denoise/torch
// beside bin/, in the build tree as in an install.
struct TorchRef {
  bool enabled = false;
  int repeats = 0;                        // timed torch runs per measurement; 0: the same as ours
  std::string dir;                        // --torch-ref; empty: $DENOISE_TORCH_REF, then BIN/../share/denoise/torch
  std::string python = "/usr/bin/python3";
  std::string blas_dir = "/usr/lib/x86_64-linux-gnu/openblas-pthread";

  std::string resolved_dir() const {
    if (!dir.empty()) return dir;
    if (const char* e = std::getenv("DENOISE_TORCH_REF"); e && *e) return e;
    return executable_dir() + "/../share/denoise/torch";
  }
  std::string script(const char* name) const {
    const std::string path = resolved_dir() + "/" + name;
    if (access(path.c_str(), R_OK) != 0)
      throw CliError("PyTorch reference " + path + " not found (it is built and installed into share/denoise/torch "
                     "beside bin/; --torch-ref DIR or DENOISE_TORCH_REF point elsewhere)");
    return path;
  }
  std::string openmp_blas_dir = "/usr/lib/x86_64-linux-gnu/openblas-openmp";

  // The thread setups the reference is timed under; a measurement keeps the fastest (the yardstick is
  // PyTorch at its best on these threads). On one thread, OpenBLAS on one thread. On more, Debian's
  // pthread OpenBLAS with as many threads as torch's OpenMP pool oversubscribes the cores (measured on 2
  // threads: the quick policy update 713 ms against 158 ms on one thread), so: BLAS single-threaded inside
  // torch's pool, and, where libopenblas0-openmp is installed, the OpenMP OpenBLAS that shares the pool.
  std::vector<std::string> envs(int threads) const {
    const std::string omp = "OMP_NUM_THREADS=" + std::to_string(threads);
    auto with = [](const std::string& dir, const std::string& e) {
      return access(dir.c_str(), R_OK) == 0 ? e + " LD_LIBRARY_PATH=" + shell_quote(dir) + " " : e + " ";
    };
    // Without OpenBLAS, Debian's torch runs its products on the reference BLAS (libblas3), many times slower:
    // the ratio would flatter us, so say so (once) rather than print it silently.
    static bool warned = false;
    if (!warned && access(blas_dir.c_str(), R_OK) != 0) {
      warned = true;
      std::fprintf(stderr, "denoise bench: warning: %s not found: PyTorch will run on the reference BLAS and its "
                   "times are not a fair yardstick (install libopenblas0-pthread and libopenblas0-openmp)\n",
                   blas_dir.c_str());
    }
    std::vector<std::string> out{with(blas_dir, omp + " OPENBLAS_NUM_THREADS=1")};
    if (threads > 1 && access(openmp_blas_dir.c_str(), R_OK) == 0)
      out.push_back(with(openmp_blas_dir, omp + " OPENBLAS_NUM_THREADS=" + std::to_string(threads)));
    return out;
  }
  std::string command(const std::string& env, const char* script_name, const std::string& args) const {
    return env + shell_quote(python) + " " + shell_quote(script(script_name)) + " " + args + " 2>&1";
  }
  // Runs the script under every setup and returns the output whose time (ms_of) is the smallest.
  std::string fastest(int threads, const char* script_name, const std::string& args,
                      const std::function<double(const std::string&)>& ms_of) const {
    std::string best;
    double best_ms = 0;
    for (const std::string& env : envs(threads)) {
      std::string out = run_command(command(env, script_name, args));
      const double ms = ms_of(out);
      if (best.empty() || ms < best_ms) best = std::move(out), best_ms = ms;
    }
    return best;
  }
  // A single run in the first setup (the correctness check, on one thread).
  std::string command(int threads, const char* script_name, const std::string& args) const {
    return command(envs(threads).front(), script_name, args);
  }
};

void add_torch_options(CLI::App* cmd, TorchRef& torch, int& rounds) {
  cmd->add_flag("--torch", torch.enabled, "Also run the PyTorch reference, interleaved with ours, and print ours/torch");
  cmd->add_option("--torch-repeats", torch.repeats, "Timed torch runs per measurement (default: --repeats)")
      ->check(CLI::Range(1, 1000));
  cmd->add_option("--rounds", rounds, "With --torch: alternating rounds of ours and torch (medians over rounds)")
      ->check(CLI::Range(1, 100))
      ->capture_default_str();
  cmd->add_option("--torch-ref", torch.dir,
                  "Directory of the PyTorch reference scripts (default $DENOISE_TORCH_REF, else share/denoise/torch beside bin/)");
  cmd->add_option("--python", torch.python, "Python with torch (Debian python3-torch)")->capture_default_str();
}

// ---- bench nn ----

struct NnBenchOptions {
  std::vector<std::string> rows{"encoder_decoder_fwd_bwd", "gru_mlp_fwd_bwd", "matmul_1024"};
  std::vector<int> threads{2};
  int repeats = 5;
  std::vector<int64_t> frames{2500, 512};
  bool json = false;
  int rounds = 3;
  TorchRef torch;
};

// A row copied out of the row callback (whose name is borrowed for the callback only).
struct OwnedRow {
  std::string name, cpu_model;
  dn_bench_row row;
};

// Runs our rows (bits of DN_BENCH_NN_*) on `threads` for the given frame counts and collects them.
std::vector<OwnedRow> run_ours_nn(int threads, int repeats, uint32_t rows, const std::vector<int64_t>& frames) {
  std::vector<OwnedRow> collected;
  dn_bench_nn_params p;
  dn_bench_nn_params_init(&p);
  p.threads = threads;
  p.repeats = repeats;
  p.rows = rows;
  p.frames = frames.empty() ? nullptr : frames.data();
  p.frames_count = frames.size();
  check(dn_bench_nn_run(
      &p,
      [](const dn_bench_row* row, void* user) -> int32_t {
        static_cast<std::vector<OwnedRow>*>(user)->push_back({row->name, row->cpu_model ? row->cpu_model : "", *row});
        return 0;
      },
      &collected));
  for (auto& r : collected) r.row.name = r.row.cpu_model = nullptr;  // borrowed for the callback only: use OwnedRow's
  return collected;
}

// The roofline fields of a row as JSON members: ", \"flops\": ..., \"peak_fraction\": ..." .
std::string roofline_json(const dn_bench_row& r, const std::string& cpu_model) {
  char buf[384];
  std::snprintf(buf, sizeof buf, ", \"flops\": %.6g, \"gflops\": %.2f, \"peak_gflops\": %.2f, \"peak_fraction\": %.4f, \"cpu_model\": \"%s\"",
                r.flops, r.gflops, r.peak_gflops, r.peak_fraction, json_escape(cpu_model).c_str());
  return buf;
}

// "  12.3 GFLOP  45.6 GFLOP/s  38% of peak" for text rows.
std::string roofline_text(double flops, double gflops, double peak_fraction) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "  %8.2f GFLOP  %7.2f GFLOP/s  %3.0f%% of peak", flops * 1e-9, gflops, 100.0 * peak_fraction);
  return buf;
}

// Printed once before the rows of a thread count: what the percentages are of.
void print_machine_line(const std::string& cpu_model, int threads, double peak_gflops, const char* where) {
  std::printf("# CPU %s; fp32 GEMM peak on %d threads: %.1f GFLOP/s (the ops' GEMM, n = 1024 and 2048, measured %s)\n",
              cpu_model.empty() ? "(unknown)" : cpu_model.c_str(), threads, peak_gflops, where);
}

void print_nn_row(const OwnedRow& owned, bool json) {
  const dn_bench_row& r = owned.row;
  const char* name = owned.name.c_str();
  if (json)
    std::printf("{\"name\": \"%s\", \"frames\": %lld, \"threads\": %d, \"ms\": %.3f, \"ms_min\": %.3f, "
                "\"repeats\": %d%s, \"impl\": \"denoise\"}\n",
                name, static_cast<long long>(r.frames), r.threads, r.ms, r.ms_min, r.repeats,
                roofline_json(r, owned.cpu_model).c_str());
  else
    std::printf("%-26s frames %6lld  threads %d  %10.2f ms (min %.2f)%s\n", name, static_cast<long long>(r.frames),
                r.threads, r.ms, r.ms_min, roofline_text(r.flops, r.gflops, r.peak_fraction).c_str());
  std::fflush(stdout);
}

// A row measured by both: per-round medians of ours and torch's.
struct Comparison {
  Comparison(std::string row_name, int64_t frame_count, int thread_count, int b = 0, int l = 0)
      : name(std::move(row_name)), frames(frame_count), threads(thread_count), batch(b), chunk(l) {}
  std::string name;
  int64_t frames = 0;
  int threads = 0;
  int batch = 0, chunk = 0;
  std::vector<double> ours, torch, ratios, ours_rss, torch_rss;
  double flops = 0;                    // of one run (the same every round)
  std::vector<double> peak_fractions;  // ours, per round: GFLOP/s over that process's measured GEMM peak
};

void print_comparison(const Comparison& c, bool json, bool train) {
  const double ours = median(c.ours), torch = median(c.torch), ratio = median(c.ratios);
  if (json) {
    std::printf("{\"name\": \"%s\", ", c.name.c_str());
    if (train)
      std::printf("\"batch\": %d, \"chunk\": %d, ", c.batch, c.chunk);
    else
      std::printf("\"frames\": %lld, ", static_cast<long long>(c.frames));
    std::printf("\"threads\": %d, \"ms\": %.3f, \"torch_ms\": %.3f, \"ratio\": %.4f, \"ratio_of_medians\": %.4f, "
                "\"rounds\": %zu",
                c.threads, ours, torch, ratio, ours / torch, c.ours.size());
    if (train)
      std::printf(", \"peak_rss_mb\": %.1f, \"torch_peak_rss_mb\": %.1f", median(c.ours_rss), median(c.torch_rss));
    if (!c.peak_fractions.empty())
      std::printf(", \"flops\": %.6g, \"peak_fraction\": %.4f", c.flops, median(c.peak_fractions));
    std::printf(", \"impl\": \"denoise_vs_pytorch\"}\n");
  } else {
    if (train)
      std::printf("%-24s %4dx%-3d threads %d  ours %10.2f ms  torch %10.2f ms  ours/torch %.3f  peak RSS ours %.0f MiB, torch %.0f MiB%s\n",
                  c.name.c_str(), c.batch, c.chunk, c.threads, ours, torch, ratio, median(c.ours_rss), median(c.torch_rss),
                  roofline_text(c.flops, c.flops / ours * 1e-6, median(c.peak_fractions)).c_str());
    else
      std::printf("%-26s frames %6lld  threads %d  ours %10.2f ms  torch %10.2f ms  ours/torch %.3f  (%zu rounds)%s\n",
                  c.name.c_str(), static_cast<long long>(c.frames), c.threads, ours, torch, ratio, c.ours.size(),
                  roofline_text(c.flops, c.flops / ours * 1e-6, median(c.peak_fractions)).c_str());
  }
  std::fflush(stdout);
}

uint32_t nn_row_bits(const std::vector<std::string>& names) {
  uint32_t bits = 0;
  for (const auto& n : names) {
    if (n == "encoder_decoder_fwd_bwd")
      bits |= DN_BENCH_NN_ENCODER_DECODER;
    else if (n == "gru_mlp_fwd_bwd")
      bits |= DN_BENCH_NN_GRU_MLP;
    else if (n == "matmul_1024")
      bits |= DN_BENCH_NN_MATMUL;
    else
      throw CliError("unknown row '" + n + "' (encoder_decoder_fwd_bwd, gru_mlp_fwd_bwd, matmul_1024)");
  }
  return bits;
}

// The "ms" member of the last JSON line of a bench/nn reference script's output.
std::function<double(const std::string&)> json_ms(const char* script) {
  return [script](const std::string& out) { return json_number(last_line_with(out, "\"ms\"", script), "ms"); };
}

void run_nn_bench(const NnBenchOptions& o) {
  const uint32_t bits = nn_row_bits(o.rows);
  if (!o.torch.enabled) {
    for (int threads : o.threads) {
      const auto rows = run_ours_nn(threads, o.repeats, bits, o.frames);
      if (!rows.empty() && !o.json)  // JSON rows carry cpu_model and peak_gflops themselves
        print_machine_line(rows.front().cpu_model, threads, rows.front().row.peak_gflops, "in this run");
      for (const auto& r : rows) print_nn_row(r, o.json);
    }
    return;
  }
  // Alternate ours and torch on each configuration, round by round, so machine load hits both alike.
  const int torch_repeats = o.torch.repeats > 0 ? o.torch.repeats : o.repeats;
  std::vector<Comparison> rows;
  for (int threads : o.threads) {
    if (bits & DN_BENCH_NN_ENCODER_DECODER)
      for (int64_t f : o.frames) rows.emplace_back("encoder_decoder_fwd_bwd", f, threads);
    if (bits & DN_BENCH_NN_GRU_MLP) rows.emplace_back("gru_mlp_fwd_bwd", 50 * 50, threads);
    if (bits & DN_BENCH_NN_MATMUL) rows.emplace_back("matmul_1024", 0, threads);
  }
  for (int round = 0; round < o.rounds; ++round)
    for (auto& c : rows) {
      double ours = 0, torch = 0;
      if (c.name == "encoder_decoder_fwd_bwd") {
        const dn_bench_row row = run_ours_nn(c.threads, o.repeats, DN_BENCH_NN_ENCODER_DECODER, {c.frames}).at(0).row;
        ours = row.ms;
        c.flops = row.flops;
        c.peak_fractions.push_back(row.peak_fraction);
        const auto ms = json_ms("encdec_torch.py");
        torch = ms(o.torch.fastest(c.threads, "encdec_torch.py",
                                   "encdec " + std::to_string(c.frames) + " " + std::to_string(c.threads) + " " +
                                       std::to_string(torch_repeats), ms));
      } else if (c.name == "gru_mlp_fwd_bwd") {
        const dn_bench_row row = run_ours_nn(c.threads, o.repeats, DN_BENCH_NN_GRU_MLP, {}).at(0).row;
        ours = row.ms;
        c.flops = row.flops;
        c.peak_fractions.push_back(row.peak_fraction);
        const auto ms = json_ms("gru_mlp.py");
        torch = ms(o.torch.fastest(c.threads, "gru_mlp.py", std::to_string(c.threads) + " " + std::to_string(torch_repeats), ms));
      } else {
        const dn_bench_row row = run_ours_nn(c.threads, o.repeats, DN_BENCH_NN_MATMUL, {}).at(0).row;
        ours = row.ms;
        c.flops = row.flops;
        c.peak_fractions.push_back(row.peak_fraction);
        const auto ms = json_ms("encdec_torch.py");
        torch = ms(o.torch.fastest(c.threads, "encdec_torch.py",
                                   "matmul " + std::to_string(c.threads) + " " + std::to_string(torch_repeats), ms));
      }
      c.ours.push_back(ours);
      c.torch.push_back(torch);
      c.ratios.push_back(ours / torch);
      if (!o.json)
        std::fprintf(stderr, "round %d: %s frames %lld threads %d: ours %.2f ms, torch %.2f ms (%.3f)\n", round + 1,
                     c.name.c_str(), static_cast<long long>(c.frames), c.threads, ours, torch, ours / torch);
    }
  for (const auto& c : rows)
    if (!c.ours.empty()) print_comparison(c, o.json, false);
}

// ---- bench train ----

struct TrainBenchOptions {
  int batch = 0, chunk = 0;  // 0: both 50 x 50 and the quick preset's
  std::string preset = "paper";
  std::string model;
  std::vector<int> threads{2};
  int repeats = 3;
  std::vector<std::string> rows{"model_update", "policy_update"};
  int state_dim = 17;  // state_sac_update: env state length
  bool json = false;
  bool child = false;  // internal: measure in this process (the parent runs one child per row)
  bool keep_grads = false;
  std::vector<std::string> settings;  // --set key=value
  int rounds = 1;
  TorchRef torch;
  std::string write_case;  // --write-case FILE: write the PyTorch reference's input and stop
  bool torch_check = false;  // --torch-check: write a case and have the reference check its losses
};

uint32_t train_row_bit(const std::string& name) {
  if (name == "model_update") return DN_BENCH_TRAIN_MODEL;
  if (name == "policy_update") return DN_BENCH_TRAIN_POLICY;
  if (name == "latent_sac_update") return DN_BENCH_TRAIN_LATENT_SAC;
  if (name == "state_sac_update") return DN_BENCH_TRAIN_STATE_SAC;
  if (name == "curl_update") return DN_BENCH_TRAIN_CURL;
  if (name == "dbc_update") return DN_BENCH_TRAIN_DBC;
  if (name == "pisac_update") return DN_BENCH_TRAIN_PISAC;
  throw CliError("unknown row '" + name +
                 "' (model_update, policy_update, latent_sac_update, state_sac_update, curl_update, dbc_update, pisac_update)");
}

constexpr uint32_t kSacRows = DN_BENCH_TRAIN_LATENT_SAC | DN_BENCH_TRAIN_STATE_SAC;
constexpr uint32_t kPixelRows = DN_BENCH_TRAIN_CURL | DN_BENCH_TRAIN_DBC | DN_BENCH_TRAIN_PISAC;
// Rows with a case of their own (one row alone): the SAC and pixel-baseline rows.
constexpr uint32_t kOwnCaseRows = kSacRows | kPixelRows;

// The world-model kind the options select: the last --set model.kind=K, else --model (the presets' is
// denoised).
std::string model_kind(const TrainBenchOptions& o) {
  std::string kind = o.model.empty() ? "denoised" : o.model;
  for (const auto& s : o.settings)
    if (s.rfind("model.kind=", 0) == 0) {
      kind = s.substr(11);
      kind.erase(0, kind.find_first_not_of(" \"'"));
      kind.erase(kind.find_last_not_of(" \"'") + 1);
    }
  return kind;
}

// The PyTorch reference script of a row's case: SAC rows have theirs, the pixel baselines theirs
// (pixel_torch.py); the model and policy updates of TIA theirs (tia_torch.py), of the rssm family
// (denoised, dreamer) denoise_torch.py.
const char* torch_script(uint32_t bit, const TrainBenchOptions& o) {
  if (bit & kSacRows) return "sac_torch.py";
  if (bit & kPixelRows) return "pixel_torch.py";
  return model_kind(o) == "tia" ? "tia_torch.py" : "denoise_torch.py";
}

// One text row of `bench train` (ours alone).
void print_train_line(const std::string& name, int batch, int chunk, int threads, double ms, double ms_min,
                      double rss_mb, const std::string& roofline) {
  std::printf("%-17s %4dx%-3d threads %d  %10.2f ms (min %.2f)  peak RSS %.0f MiB%s\n", name.c_str(), batch, chunk,
              threads, ms, ms_min, rss_mb, roofline.c_str());
}

void print_train_row(const dn_bench_row& r, bool json) {
  if (json)
    std::printf("{\"name\": \"%s\", \"batch\": %d, \"chunk\": %d, \"threads\": %d, \"ms\": %.3f, \"ms_min\": %.3f, "
                "\"repeats\": %d, \"peak_rss_mb\": %.1f%s, \"impl\": \"denoise\"}\n",
                r.name, r.batch, r.chunk, r.threads, r.ms, r.ms_min, r.repeats, r.peak_rss_mb,
                roofline_json(r, r.cpu_model ? r.cpu_model : "").c_str());
  else
    print_train_line(r.name, r.batch, r.chunk, r.threads, r.ms, r.ms_min, r.peak_rss_mb,
                     roofline_text(r.flops, r.gflops, r.peak_fraction));
  std::fflush(stdout);
}

// The cpu_model member of a one-line JSON object.
std::string json_cpu_model(const std::string& line) {
  const std::string key = "\"cpu_model\": \"";
  const auto at = line.find(key);
  if (at == std::string::npos) return "";
  const auto end = line.find('"', at + key.size());
  return line.substr(at + key.size(), end == std::string::npos ? std::string::npos : end - at - key.size());
}

// The C API's parameters for one configuration; `settings` holds the pointers and must outlive them.
dn_bench_train_params train_params(const TrainBenchOptions& o, int threads, int batch, int chunk, uint32_t rows,
                                   std::vector<const char*>& settings) {
  dn_bench_train_params p;
  dn_bench_train_params_init(&p);
  p.preset = o.preset.c_str();
  p.model = o.model.empty() ? nullptr : o.model.c_str();
  p.batch = batch;
  p.chunk = chunk;
  p.threads = threads;
  p.repeats = o.repeats;
  p.rows = rows;
  p.release_grads = o.keep_grads ? 0 : 1;
  p.state_dim = o.state_dim;
  settings.clear();
  for (const auto& s : o.settings) settings.push_back(s.c_str());
  p.settings = settings.data();
  p.settings_count = settings.size();
  return p;
}

// Runs the rows in this process and prints them.
void run_train_rows_here(const TrainBenchOptions& o, int threads, int batch, int chunk, uint32_t rows, bool json) {
  std::vector<const char*> settings;
  const dn_bench_train_params p = train_params(o, threads, batch, chunk, rows, settings);
  bool as_json = json;
  check(dn_bench_train_run(
      &p,
      [](const dn_bench_row* row, void* user) -> int32_t {
        print_train_row(*row, *static_cast<bool*>(user));
        return 0;
      },
      &as_json));
}

// One row in a fresh child process of this tool, so its peak RSS is the row's alone (as the reference
// runs one configuration per process). Returns the child's JSON line.
std::string run_train_row_child(const TrainBenchOptions& o, int threads, int batch, int chunk, const std::string& row) {
  std::array<char, 4096> self{};
  const ssize_t n = readlink("/proc/self/exe", self.data(), self.size() - 1);
  if (n <= 0) throw CliError("cannot find this executable (/proc/self/exe) to run a child benchmark");
  std::string cmd = shell_quote(std::string(self.data(), static_cast<size_t>(n))) + " bench train --child --json" +
                    " --preset " + shell_quote(o.preset) + " --threads " + std::to_string(threads) + " --repeats " +
                    std::to_string(o.repeats) + " --rows " + row + " --state-dim " + std::to_string(o.state_dim);
  if (batch > 0) cmd += " --batch " + std::to_string(batch);  // 0: the row's preset's (state_sac_update)
  if (chunk > 0) cmd += " --chunk " + std::to_string(chunk);
  if (!o.model.empty()) cmd += " --model " + shell_quote(o.model);
  if (o.keep_grads) cmd += " --keep-grads";
  for (const auto& s : o.settings) cmd += " --set " + shell_quote(s);
  return last_line_with(run_command(cmd + " 2>&1"), "\"ms\"", "denoise bench train --child");
}

// A temporary directory for case files, removed with its files when the object goes.
struct TempDir {
  std::string path;
  TempDir() {
    std::string tmpl = (std::getenv("TMPDIR") ? std::string(std::getenv("TMPDIR")) : std::string("/tmp")) + "/denoise-bench-XXXXXX";
    if (!mkdtemp(tmpl.data())) throw CliError("cannot create a temporary directory " + tmpl);
    path = tmpl;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);  // best effort: a leftover temporary directory is harmless
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
};

// The reference's input for `rows`: one SAC or pixel-baseline row's bit alone, or the model and policy updates'
// case. A pixel row's chunk is always its method's window (2, PI-SAC 5).
void write_case(const TrainBenchOptions& o, int threads, int batch, int chunk, uint32_t rows, const std::string& path) {
  if (rows & kPixelRows) chunk = 0;
  std::vector<const char*> settings;
  const dn_bench_train_params p = train_params(o, threads, batch, chunk, rows, settings);
  check(dn_bench_train_write_case(&p, path.c_str()));
}

void run_train_bench(const TrainBenchOptions& o) {
  uint32_t bits = 0;
  for (const auto& r : o.rows) bits |= train_row_bit(r);
  if (!o.write_case.empty()) {
    // One SAC or pixel row selected alone: its case; otherwise the model and policy updates' (C API errors on a mix).
    write_case(o, o.threads.front(), o.batch, o.chunk, bits, o.write_case);
    std::fprintf(stderr, "wrote %s\n", o.write_case.c_str());
    return;
  }
  if (o.torch_check) {
    // Our losses, gradient norms and updated parameters against the PyTorch reference's, one case per
    // selected kind: the model and policy updates together, each SAC and pixel-baseline row alone.
    TempDir dir;
    std::vector<uint32_t> cases;
    if (bits & (DN_BENCH_TRAIN_MODEL | DN_BENCH_TRAIN_POLICY)) cases.push_back(DN_BENCH_TRAIN_ALL);
    for (uint32_t bit : {DN_BENCH_TRAIN_LATENT_SAC, DN_BENCH_TRAIN_STATE_SAC, DN_BENCH_TRAIN_CURL, DN_BENCH_TRAIN_DBC,
                         DN_BENCH_TRAIN_PISAC})
      if (bits & bit) cases.push_back(bit);
    for (uint32_t rows : cases) {
      const std::string path = dir.path + "/case-" + std::to_string(rows) + ".safetensors";
      write_case(o, o.threads.front(), o.batch, o.chunk, rows, path);
      const std::string out = run_command(o.torch.command(1, torch_script(rows, o), "check " + shell_quote(path)));
      std::printf("%s", out.c_str());
    }
    return;
  }
  for (const auto& s : o.settings)
    if (s.rfind("train.batch_size", 0) == 0 || s.rfind("train.chunk_length", 0) == 0)
      throw CliError("--set " + s + ": use --batch and --chunk for the batch shape");
  if (o.child) {
    for (int threads : o.threads) run_train_rows_here(o, threads, o.batch, o.chunk, bits, o.json);
    return;
  }
  // Configurations: the given batch x chunk, or 50 x 50 and the quick preset's (16 x 32); the state SAC and
  // pixel-baseline rows take their variants' batches (B x 2) unless --batch is given (their chunk is 2).
  std::vector<std::pair<int, int>> shapes;
  const bool given_shape = o.batch > 0 || o.chunk > 0;
  if (given_shape)
    shapes.emplace_back(o.batch > 0 ? o.batch : 50, o.chunk > 0 ? o.chunk : 50);
  else
    shapes = {{50, 50}, {16, 32}};
  std::vector<Comparison> rows;
  for (int threads : o.threads)
    for (size_t shape = 0; shape < shapes.size(); ++shape)
      for (const auto& r : o.rows) {
        const bool pixel = r == "curl_update" || r == "dbc_update" || r == "pisac_update";
        const int window = r == "pisac_update" ? 5 : 2;
        if (pixel && given_shape)
          rows.emplace_back(r, int64_t{shapes[shape].first} * window, threads, shapes[shape].first, window);
        else if ((r != "state_sac_update" && !pixel) || given_shape)
          rows.emplace_back(r, int64_t{shapes[shape].first} * shapes[shape].second, threads, shapes[shape].first,
                            shapes[shape].second);
        else if (shape == 0)
          rows.emplace_back(r, 0, threads, 0, 0);  // the shape comes back with the row
      }
  const int rounds = o.torch.enabled ? o.rounds : 1;
  TempDir cases;  // the reference's input, one case per batch shape
  int machine_line_threads = 0;  // the thread count whose machine line was printed last
  for (int round = 0; round < rounds; ++round)
    for (auto& c : rows) {
      const std::string ours = run_train_row_child(o, c.threads, c.batch, c.chunk, c.name);
      if (c.batch == 0) {
        // The row's own shape, which the reference's case below is then written for.
        c.batch = static_cast<int>(json_number(ours, "batch"));
        c.chunk = static_cast<int>(json_number(ours, "chunk"));
        c.frames = int64_t{c.batch} * c.chunk;
      }
      c.ours.push_back(json_number(ours, "ms"));
      c.ours_rss.push_back(json_number(ours, "peak_rss_mb"));
      c.flops = json_number(ours, "flops");
      c.peak_fractions.push_back(json_number(ours, "peak_fraction"));
      if (!o.json && machine_line_threads != c.threads) {
        // Each row's percentage is of the peak measured in its own process; this line shows the first.
        print_machine_line(json_cpu_model(ours), c.threads, json_number(ours, "peak_gflops"), "in each row's process");
        machine_line_threads = c.threads;
      }
      if (!o.torch.enabled) {
        if (o.json)
          std::printf("%s\n", ours.c_str());
        else
          print_train_line(c.name, c.batch, c.chunk, c.threads, c.ours.back(), json_number(ours, "ms_min"),
                           c.ours_rss.back(), roofline_text(c.flops, json_number(ours, "gflops"), c.peak_fractions.back()));
        std::fflush(stdout);
        continue;
      }
      // The reference runs the same networks, settings and batch: the case our side writes for the shape.
      // The model and policy rows share one case per shape; a SAC or pixel-baseline row has its own.
      const uint32_t bit = train_row_bit(c.name);
      const uint32_t case_rows = (bit & kOwnCaseRows) ? bit : DN_BENCH_TRAIN_ALL;
      const char* script = torch_script(bit, o);
      const std::string case_path = cases.path + "/case-" + std::to_string(case_rows) + "-" + std::to_string(c.batch) + "x" +
                                    std::to_string(c.chunk) + ".safetensors";
      if (access(case_path.c_str(), R_OK) != 0) write_case(o, c.threads, c.batch, c.chunk, case_rows, case_path);
      const std::string mode = c.name == "model_update" ? "model" : c.name == "policy_update" ? "policy"
                               : (bit & kPixelRows)       ? "pixel"
                                                          : "sac";
      const auto ms = [script](const std::string& out) {
        return 1000.0 * json_number(last_line_with(out, "RESULT ", script), "median_s");
      };
      const std::string out = o.torch.fastest(
          c.threads, script,
          "time " + shell_quote(case_path) + " --mode " + mode + " --threads " + std::to_string(c.threads) +
              " --repeats " + std::to_string(o.torch.repeats > 0 ? o.torch.repeats : o.repeats),
          ms);
      const std::string line = last_line_with(out, "RESULT ", script);
      c.torch.push_back(ms(out));
      c.torch_rss.push_back(json_number(line, "peak_rss_mib"));
      c.ratios.push_back(c.ours.back() / c.torch.back());
      if (!o.json)
        std::fprintf(stderr, "round %d: %s %dx%d threads %d: ours %.2f ms (%.0f MiB), torch %.2f ms (%.0f MiB): %.3f\n",
                     round + 1, c.name.c_str(), c.batch, c.chunk, c.threads, c.ours.back(), c.ours_rss.back(),
                     c.torch.back(), c.torch_rss.back(), c.ratios.back());
    }
  if (o.torch.enabled)
    for (const auto& c : rows) print_comparison(c, o.json, true);
}

}  // namespace

void add_bench_command(CLI::App& app) {
  auto* bench = app.add_subcommand("bench", "Benchmarks (median timings, ratios against a baseline in the same run)");
  bench->require_subcommand(1);
  auto opts = std::make_shared<EnvBenchOptions>();
  auto* env = bench->add_subcommand("env", "Agent steps per second: physics only, and physics + 64x64 render");
  env->add_option("--env", opts->env_ids, "Environment ids (repeat or comma-separate); the first is the baseline")
      ->delimiter(',')
      ->capture_default_str();
  env->add_option("--steps", opts->steps, "Agent steps per timed run")->check(CLI::Range(1, 100000000))->capture_default_str();
  env->add_option("--repeats", opts->repeats, "Timed runs (the median is reported)")->check(CLI::Range(1, 1000))->capture_default_str();
  env->add_option("--seed", opts->seed, "Env and action seed")->capture_default_str();
  env->add_flag("--json", opts->json, "One JSON object per line");
  env->callback([opts] { run_env_bench(*opts); });

  auto nn_opts = std::make_shared<NnBenchOptions>();
  auto* nn = bench->add_subcommand("nn", "Network engine: conv encoder+decoder, GRU/MLP stack, matmul (forward+backward)");
  nn->add_option("--threads", nn_opts->threads, "Worker threads (comma-separate to run several)")
      ->delimiter(',')
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  nn->add_option("--repeats", nn_opts->repeats, "Timed runs per row (the median is reported)")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  nn->add_option("--frames", nn_opts->frames, "Encoder+decoder frame counts")
      ->delimiter(',')
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 20))
      ->capture_default_str();
  nn->add_option("--rows", nn_opts->rows, "Rows to run: encoder_decoder_fwd_bwd, gru_mlp_fwd_bwd, matmul_1024")
      ->delimiter(',')
      ->capture_default_str();
  nn->add_flag("--json", nn_opts->json, "One JSON object per line");
  add_torch_options(nn, nn_opts->torch, nn_opts->rounds);
  nn->callback([nn_opts] { run_nn_bench(*nn_opts); });

  auto train_opts = std::make_shared<TrainBenchOptions>();
  auto* train = bench->add_subcommand(
      "train", "One world-model update and one policy update (default: at 50x50 and at the quick preset's 16x32), "
               "and on request one latent or state SAC update");
  train->add_option("--batch", train_opts->batch, "Chunks per batch B")->check(CLI::Range(1, 100000));
  train->add_option("--chunk", train_opts->chunk, "Steps per chunk L")->check(CLI::Range(2, 100000));
  train->add_option("--preset", train_opts->preset, "Network configuration preset")->capture_default_str();
  train->add_option("--model", train_opts->model,
                    "World model: denoised, dreamer or tia (TIA's PyTorch reference: bench/torch/tia_torch.py)");
  train->add_option("--threads", train_opts->threads, "Worker threads (comma-separate to run several)")
      ->delimiter(',')
      ->check(CLI::Range(1, 1024))
      ->capture_default_str();
  train->add_option("--repeats", train_opts->repeats, "Timed updates per row (the median is reported)")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  train->add_option("--rows", train_opts->rows,
                    "Rows to run: model_update, policy_update, latent_sac_update (policy.kind=sac on the preset's "
                    "world model, batch x chunk signal features), state_sac_update (the preset's --model state SAC "
                    "and its batch unless --batch/--chunk), curl_update, dbc_update, pisac_update (the preset's --model "
                    "curl / dbc / pisac on random 3-frame stacks)")
      ->delimiter(',')
      ->capture_default_str();
  train->add_option("--state-dim", train_opts->state_dim, "state_sac_update: env state length (17: cheetah)")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  train->add_option("--set", train_opts->settings, "Config setting key=value on the preset (repeatable)");
  train->add_option("--write-case", train_opts->write_case,
                    "Write the PyTorch reference's input for this configuration (networks, batch, our losses) and stop");
  train->add_flag("--torch-check", train_opts->torch_check,
                  "Check the PyTorch reference's losses, gradient norms and updated parameters against ours on this configuration");
  train->add_flag("--json", train_opts->json, "One JSON object per line");
  train->add_flag("--keep-grads", train_opts->keep_grads,
                  "Keep every intermediate gradient until the update ends (default: recycle them, as PyTorch frees them)");
  train->add_flag("--child", train_opts->child, "Measure in this process only (internal: one row per process)")
      ->group("");
  add_torch_options(train, train_opts->torch, train_opts->rounds);
  train->callback([train_opts] { run_train_bench(*train_opts); });
}

}  // namespace dn::cli
