// denoise train: online training of a Denoised MDP (or Dreamer) agent, resumable from its run directory.
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "cli/commands.h"
#include "cli/common.h"

namespace dn::cli {
namespace {

std::atomic<bool> stop_requested{false};
void request_stop(int) { stop_requested.store(true); }

struct TrainOptions {
  std::string env_id;
  std::string model;
  std::string learner;
  std::string preset = "quick";
  std::string config_file;
  std::vector<std::string> settings;
  int64_t steps = 0;
  std::string out;
  int64_t seed = -1;
  int threads = 2;
  std::string distributed = "auto";
};

struct Progress {
  int64_t total = 0;
  bool tty = false;
  std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
  int64_t start_steps = -1;
  double last_return = NAN, last_eval = NAN, loss_obs = NAN, kl_x = NAN, kl_y = NAN, updates_per_s = NAN;
  double q_loss = NAN, alpha = NAN;  // SAC learners
  std::string time_split;  // the run's closing time record, formatted
};

std::string format_eta(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "--:--";
  const long s = static_cast<long>(seconds);
  char buf[32];
  std::snprintf(buf, sizeof buf, "%ld:%02ld:%02ld", s / 3600, s / 60 % 60, s % 60);
  return buf;
}

// The trainer's closing record (time/frac/<part>): where this invocation's wall time went.
std::string format_time_split(const dn_metrics* m) {
  static const std::pair<const char*, const char*> parts[] = {
      {"env", "env steps"},   {"act", "acting"}, {"replay", "replay"},         {"model_update", "model update"},
      {"policy_update", "policy update"}, {"test", "test episodes"}, {"checkpoint", "checkpoints"}, {"other", "other"}};
  std::string out = "time: " + format_eta(dn_metrics_find(m, "time/wall_s", NAN)) + " wall;";
  const char* sep = " ";
  for (const auto& [key, label] : parts) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%s%s %.1f%%", sep, label, 100.0 * dn_metrics_find(m, (std::string("time/frac/") + key).c_str(), 0));
    out += buf;
    sep = ", ";
  }
  return out;
}

int32_t on_progress(const dn_metrics* m, void* user) {
  auto& p = *static_cast<Progress*>(user);
  if (!std::isnan(dn_metrics_find(m, "time/wall_s", NAN))) {
    p.time_split = format_time_split(m);
    return 0;
  }
  const double steps = dn_metrics_find(m, "env_steps", 0);
  if (p.start_steps < 0) p.start_steps = static_cast<int64_t>(steps);
  p.last_return = dn_metrics_find(m, "episode/return", p.last_return);
  p.last_eval = dn_metrics_find(m, "eval/return_mean", p.last_eval);
  p.loss_obs = dn_metrics_find(m, "train/loss/obs", p.loss_obs);
  p.kl_x = dn_metrics_find(m, "train/loss/kl_x", p.kl_x);
  p.kl_y = dn_metrics_find(m, "train/loss/kl_y", p.kl_y);
  p.updates_per_s = dn_metrics_find(m, "train/updates_per_s", p.updates_per_s);
  p.q_loss = dn_metrics_find(m, "train/policy/q_loss", p.q_loss);
  p.alpha = dn_metrics_find(m, "train/policy/alpha", p.alpha);
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - p.start).count();
  const double rate = (steps - static_cast<double>(p.start_steps)) / std::max(elapsed, 1e-9);
  const double eta = rate > 0 ? (static_cast<double>(p.total) - steps) / rate : NAN;
  // The losses of what is trained: the world model's (obs, KLs) if there is one, SAC's Q loss and temperature.
  char losses[96] = "", sac[64] = "";
  if (!std::isnan(p.loss_obs)) std::snprintf(losses, sizeof losses, " | obs %8.1f kl_x %5.2f kl_y %5.2f", p.loss_obs, p.kl_x, p.kl_y);
  if (!std::isnan(p.q_loss)) std::snprintf(sac, sizeof sac, " | q %7.3f alpha %6.4f", p.q_loss, p.alpha);
  char line[360];
  std::snprintf(line, sizeof line, "%8.0f/%lld env steps (%3.0f%%) | return %6.1f | eval %6.1f%s%s | %5.2f upd/s | ETA %s",
                steps, static_cast<long long>(p.total), 100.0 * steps / std::max<int64_t>(p.total, 1), p.last_return,
                p.last_eval, losses, sac, p.updates_per_s, format_eta(eta).c_str());
  if (p.tty)
    std::fprintf(stderr, "\r%s\033[K", line);
  else
    std::fprintf(stderr, "%s\n", line);
  std::fflush(stderr);
  return stop_requested.load() ? 1 : 0;
}

// On resume the progress line starts from the run's last logged values (RUN/metrics.jsonl), not blanks.
void seed_from_metrics_file(const std::string& run_dir, Progress& p) {
  std::ifstream in(run_dir + "/metrics.jsonl");
  const std::pair<const char*, double*> keys[] = {{"\"episode/return\":", &p.last_return},
                                                  {"\"eval/return_mean\":", &p.last_eval},
                                                  {"\"train/loss/obs\":", &p.loss_obs},
                                                  {"\"train/loss/kl_x\":", &p.kl_x},
                                                  {"\"train/loss/kl_y\":", &p.kl_y},
                                                  {"\"train/updates_per_s\":", &p.updates_per_s}};
  for (std::string line; std::getline(in, line);)
    for (const auto& [key, value] : keys)
      if (const size_t at = line.find(key); at != std::string::npos)
        *value = std::strtod(line.c_str() + at + std::strlen(key), nullptr);
}

void run_train(const TrainOptions& o) {
  std::vector<const char*> settings;
  const std::string learner = "policy.kind=" + o.learner;
  if (!o.learner.empty()) settings.push_back(learner.c_str());  // first: a --set may still override it
  for (const auto& s : o.settings) settings.push_back(s.c_str());
  dn_trainer_params params;
  dn_trainer_params_init(&params);
  params.preset = o.preset.c_str();
  params.model = o.model.empty() ? nullptr : o.model.c_str();
  params.config_file = o.config_file.empty() ? nullptr : o.config_file.c_str();
  params.settings = settings.data();
  params.settings_count = settings.size();
  params.env_id = o.env_id.empty() ? nullptr : o.env_id.c_str();
  params.seed = o.seed;
  params.run_dir = o.out.c_str();
  params.threads = o.threads;
  params.distributed = o.distributed.c_str();
  dn_trainer* trainer = nullptr;
  check(dn_trainer_create(&trainer, &params));
  std::unique_ptr<dn_trainer, void (*)(dn_trainer*)> owner(trainer, dn_trainer_destroy);
  // In a multi-process run rank 0 reports (progress is called there only); the others train quietly.
  const bool reporter = dn_trainer_rank(trainer) == 0;
  const int processes = dn_trainer_processes(trainer);

  if (reporter) {
    char procs[48] = "";
    if (processes > 1) std::snprintf(procs, sizeof procs, "%d processes x ", processes);
    std::fprintf(stderr, "%s %s at %lld env steps (run directory %s, %s%d threads)\n",
                 dn_trainer_resumed(trainer) ? "resuming" : "training", o.env_id.empty() ? "" : o.env_id.c_str(),
                 static_cast<long long>(dn_trainer_env_steps(trainer)), o.out.c_str(), procs, o.threads);
  }
  Progress progress;
  progress.total = o.steps;
  progress.tty = ::isatty(STDERR_FILENO) != 0;
  if (dn_trainer_resumed(trainer)) seed_from_metrics_file(o.out, progress);
  // SIGINT / SIGTERM / SIGUSR1: finish the current episode, checkpoint, exit 0 (re-run to resume). Under
  // mpirun, SIGUSR1 is the one to send: mpirun forwards it to every rank and waits for them, while on
  // SIGINT or SIGTERM it aborts the job (the ranks get SIGTERM, then SIGKILL).
  std::signal(SIGINT, request_stop);
  std::signal(SIGTERM, request_stop);
  std::signal(SIGUSR1, request_stop);
  const dn_status status = dn_trainer_run(trainer, o.steps, on_progress, &progress);
  std::signal(SIGINT, SIG_DFL);
  std::signal(SIGTERM, SIG_DFL);
  std::signal(SIGUSR1, SIG_DFL);
  if (!reporter) {
    if (status != DN_EABORTED) check(status);
    return;
  }
  if (progress.tty) std::fprintf(stderr, "\n");
  if (!progress.time_split.empty()) std::fprintf(stderr, "%s\n", progress.time_split.c_str());
  if (status == DN_EABORTED) {
    std::fprintf(stderr, "stopped at %lld env steps with a checkpoint; run the same command again to resume\n",
                 static_cast<long long>(dn_trainer_env_steps(trainer)));
    return;
  }
  check(status);
  std::fprintf(stderr, "done: %lld env steps; last eval return %.1f; run directory %s\n",
               static_cast<long long>(dn_trainer_env_steps(trainer)), progress.last_eval, o.out.c_str());
}

}  // namespace

void add_train_command(CLI::App& app) {
  auto o = std::make_shared<TrainOptions>();
  auto* cmd = app.add_subcommand("train", "Train a Denoised MDP (or Dreamer, TIA, state SAC) agent online; re-running resumes");
  cmd->add_option("--env", o->env_id, "Environment id (default: the config's env.id, reacher_easy)");
  cmd->add_option("--model", o->model,
                  "denoised, dreamer, tia (task and distractor latent MDPs with a pixel mask, Fu et al. 2021), or "
                  "state (SAC on the env's true state: no pixels, no world model; the paper's upper bound), or curl (SAC on a "
                  "contrastive encoder of 3 stacked 100x100 frames cropped to 84, Laskin et al. 2020; no world model), or dbc "
                  "(SAC on a bisimulation-trained encoder of 3 stacked 84x84 frames, Zhang et al. 2021), or pisac (SAC on "
                  "a predictive-information encoder of 3 stacked 84x84 frames, Lee et al. 2020, no augmentation)")
      ->check(CLI::IsMember({"denoised", "dreamer", "tia", "state", "curl", "dbc", "pisac"}));
  cmd->add_option("--learner", o->learner,
                  "Policy learner: backprop (through the learned dynamics, the default) or sac (soft actor-critic on "
                  "the posterior signal features); sets policy.kind")
      ->check(CLI::IsMember({"backprop", "sac"}));
  cmd->add_option("--preset", o->preset, "paper, quick or debug")->capture_default_str();
  cmd->add_option("--config", o->config_file, "TOML file of config keys")->check(CLI::ExistingFile);
  cmd->add_option("--set", o->settings, "key=value, repeatable (e.g. --set model.kl.beta_y=0.125)");
  cmd->add_option("--steps", o->steps, "Total env steps of the run (after action repeat)")->required()->check(CLI::PositiveNumber);
  cmd->add_option("--out", o->out, "Run directory")->required();
  cmd->add_option("--seed", o->seed, "Root seed (default: the config's train.seed)")->check(CLI::NonNegativeNumber);
  cmd->add_option("--threads", o->threads, "Worker threads (per process under mpirun)")->check(CLI::Range(1, 256))->capture_default_str();
  cmd->add_option("--distributed", o->distributed,
                  "auto: one run over every process when started by mpirun or srun (train.batch_size / N rows "
                  "each), one process otherwise; mpi: always MPI; none: never")
      ->check(CLI::IsMember({"auto", "mpi", "none"}))
      ->capture_default_str();
  cmd->callback([o] { run_train(*o); });
}

}  // namespace dn::cli
