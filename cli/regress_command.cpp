// denoise regress: the joint-position regression experiment (paper §5.1, Figure 5). Collects labelled
// frames of an env with a mix of policies, trains a conv encoder (fine-tuned from a run, or from
// scratch) plus an MLP head to predict the first K state values, and reports the test MSE over training.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <vector>

#include "cli/commands.h"
#include "cli/common.h"

namespace dn::cli {
namespace {

struct RegressOptions {
  std::string env_id = "desk_tv_green_hue_noisy";
  std::string encoder, like, preset = "paper";
  bool scratch = false;
  int64_t train_size = 0, test_size = 0;
  int label_dims = 9, label_offset = 0;
  int64_t steps = 5000, eval_every = 250;
  int batch = 32, hidden = 256, frame_stride = 5, threads = 1, frames = 1;
  double lr = 8e-5, weight_decay = -1;
  bool no_agent_policy = false;
  uint64_t seed = 0;
  bool json = false;
  std::string out;
};

std::string num(double v, const char* fmt = "%.6g") {
  if (!std::isfinite(v)) return "null";
  char buf[40];
  std::snprintf(buf, sizeof buf, fmt, v);
  return buf;
}

struct Printer {
  bool json = false, header_printed = false;
  int64_t last_frames_shown[2] = {-1, -1};
};

int32_t on_progress(const dn_regress_progress* p, void* user) {
  auto& printer = *static_cast<Printer*>(user);
  if (p->phase == DN_REGRESS_COLLECT) {
    // about every 10% of a set, and its end
    int64_t& last = printer.last_frames_shown[p->set ? 1 : 0];
    if (p->frames == p->frames_total || last < 0 || (p->frames - last) * 10 >= p->frames_total) {
      std::fprintf(stderr, "collecting %s frames: %lld / %lld\n", p->set ? "test" : "training",
                   static_cast<long long>(p->frames), static_cast<long long>(p->frames_total));
      last = p->frames;
    }
  } else if (!printer.json) {
    if (!printer.header_printed) std::printf("%8s  %12s  %12s\n", "step", "train_mse", "test_mse");
    printer.header_printed = true;
    std::printf("%8lld  %12s  %12s\n", static_cast<long long>(p->step), num(p->train_mse).c_str(),
                num(p->test_mse).c_str());
    std::fflush(stdout);
  }
  return 0;
}

std::string to_json(const RegressOptions& o, const dn_regress_params& p, const dn_regress_result& r,
                    const std::vector<int64_t>& steps, const std::vector<double>& test, const std::vector<double>& train,
                    const std::vector<double>& per_dim) {
  std::string s = "{";
  auto field = [&](const std::string& k, const std::string& v) { s += (s.size() > 1 ? ", \"" : "\"") + k + "\": " + v; };
  auto str = [](const std::string& v) { return "\"" + json_escape(v) + "\""; };
  field("env", str(o.env_id));
  field("encoder", o.encoder.empty() ? "null" : str(o.encoder));
  field("scratch", o.scratch ? "true" : "false");
  field("architecture", !o.encoder.empty() ? str(o.encoder) : !o.like.empty() ? str(o.like) : str("preset " + o.preset));
  field("fine_tuned", r.fine_tuned ? "true" : "false");
  field("train_size", std::to_string(r.train_rows));
  field("test_size", std::to_string(r.test_rows));
  field("label_dims", std::to_string(r.label_dims));
  field("label_offset", std::to_string(p.label_offset));
  field("image_size", std::to_string(r.image_size));
  field("policies", std::to_string(r.policies));
  field("steps", std::to_string(p.steps));
  field("eval_every", std::to_string(p.eval_every));
  field("batch", std::to_string(p.batch));
  field("hidden", std::to_string(p.hidden));
  field("lr", num(p.lr));
  field("weight_decay", num(r.weight_decay));
  field("frame_stride", std::to_string(p.frame_stride));
  field("frames", std::to_string(p.frames));
  field("seed", std::to_string(p.seed));
  field("threads", std::to_string(p.threads));
  field("encoder_parameters", std::to_string(r.encoder_parameters));
  field("head_parameters", std::to_string(r.head_parameters));
  field("embedding_size", std::to_string(r.embedding_size));
  std::string a = "[", b = "[", c = "[", d = "[";
  for (size_t i = 0; i < steps.size(); ++i) {
    const char* sep = i ? ", " : "";
    a += sep + std::to_string(steps[i]);
    b += sep + num(test[i]);
    c += sep + num(train[i]);
  }
  for (size_t i = 0; i < per_dim.size(); ++i) d += (i ? ", " : "") + num(per_dim[i]);
  field("curve", "{\"step\": " + a + "], \"test_mse\": " + b + "], \"train_mse\": " + c + "]}");
  field("final_train_mse", num(r.final_train_mse));
  field("final_test_mse", num(r.final_test_mse));
  field("final_test_mse_per_dim", d + "]");
  field("baseline_test_mse", num(r.baseline_test_mse));
  field("collect_seconds", num(r.collect_seconds, "%.2f"));
  field("train_seconds", num(r.train_seconds, "%.2f"));
  return s + "}";
}

void run_regress(const RegressOptions& o) {
  if (o.encoder.empty() == !o.scratch) throw CliError("give exactly one of --encoder RUN and --scratch");
  if (!o.like.empty() && !o.scratch) throw CliError("--like RUN goes with --scratch (it takes RUN's architecture)");
  if (o.batch > o.train_size)
    throw CliError("--batch " + std::to_string(o.batch) + " is larger than --train-size " + std::to_string(o.train_size));
  std::filesystem::path out_dir;
  if (!o.out.empty()) {
    out_dir = o.out;
    std::error_code ec;
    std::filesystem::create_directories(out_dir, ec);
    if (ec) throw CliError("cannot create " + o.out + ": " + ec.message());
  }
  dn_regress_params p;
  dn_regress_params_init(&p);
  p.env_id = o.env_id.c_str();
  const std::string& run = o.encoder.empty() ? o.like : o.encoder;
  p.encoder_run = run.empty() ? nullptr : run.c_str();
  p.scratch = o.scratch ? 1 : 0;
  p.preset = o.preset.c_str();
  p.train_size = o.train_size;
  p.test_size = o.test_size;
  p.label_dims = o.label_dims;
  p.label_offset = o.label_offset;
  p.steps = o.steps;
  p.eval_every = o.eval_every;
  p.batch = o.batch;
  p.hidden = o.hidden;
  p.lr = o.lr;
  p.weight_decay = o.weight_decay;
  p.frame_stride = o.frame_stride;
  p.use_agent_policy = o.no_agent_policy ? 0 : 1;
  p.seed = o.seed;
  p.threads = o.threads;
  p.frames = o.frames;
  size_t points = 0;
  check(dn_regress_curve_points(&p, &points));
  std::vector<int64_t> steps(points);
  std::vector<double> test(points), train(points), per_dim(static_cast<size_t>(o.label_dims));
  Printer printer;
  printer.json = o.json;
  if (!o.json) {
    std::printf("regress on %s: %s, %lld training / %lld test frames, %d label dims, seed %llu\n", o.env_id.c_str(),
                o.scratch ? ("from scratch (architecture of " + (o.like.empty() ? "preset " + o.preset : o.like) + ")").c_str()
                          : ("fine-tuning the encoder of " + o.encoder).c_str(),
                static_cast<long long>(o.train_size), static_cast<long long>(o.test_size), o.label_dims,
                static_cast<unsigned long long>(o.seed));
    std::fflush(stdout);
  }
  dn_regress_result r = DN_REGRESS_RESULT_INIT;
  check(dn_regress_run(&p, on_progress, &printer, &r, steps.data(), test.data(), train.data(), points, per_dim.data(),
                       per_dim.size()));
  const std::string json = to_json(o, p, r, steps, test, train, per_dim);
  if (o.json) {
    std::printf("%s\n", json.c_str());
  } else {
    std::printf("final: train MSE %s, test MSE %s (predicting the training mean: %s); %d policies, weight decay %g, "
                "encoder %lld + head %lld parameters; collection %.1f s, training %.1f s\n",
                num(r.final_train_mse).c_str(), num(r.final_test_mse).c_str(), num(r.baseline_test_mse).c_str(),
                r.policies, r.weight_decay, static_cast<long long>(r.encoder_parameters),
                static_cast<long long>(r.head_parameters), r.collect_seconds, r.train_seconds);
    std::printf("final test MSE per dim:");
    for (double v : per_dim) std::printf(" %s", num(v, "%.4g").c_str());
    std::printf("\n");
  }
  if (!o.out.empty()) {
    const std::string json_path = (out_dir / "regress.json").string(), png_path = (out_dir / "regress.png").string();
    {
      std::ofstream f(json_path);
      f << json << "\n";
      if (!f) throw CliError("cannot write " + json_path);
    }
    std::vector<double> x(steps.begin(), steps.end()), base(points, r.baseline_test_mse);
    const std::string test_label = "test", train_label = "train (minibatches)";
    dn_plot_curve curves[3] = {DN_PLOT_CURVE_INIT, DN_PLOT_CURVE_INIT, DN_PLOT_CURVE_INIT};
    // drawn in order: the reference first, the test curve last (on top)
    curves[0].label = "test, predicting the mean";
    curves[0].x = x.data();
    curves[0].y = base.data();
    curves[0].count = points;
    curves[1].label = train_label.c_str();
    curves[1].x = x.data();
    curves[1].y = train.data();
    curves[1].count = points;
    curves[2].label = test_label.c_str();
    curves[2].x = x.data();
    curves[2].y = test.data();
    curves[2].count = points;
    const std::string title = "regression of " + std::to_string(r.label_dims) + " state dims on " + o.env_id + ", " +
                              std::to_string(r.train_rows) + " frames, " + (o.scratch ? "scratch" : "fine-tuned") +
                              ": MSE";
    check(dn_plot_curves(curves, 3, title.c_str(), "training steps", 1, png_path.c_str(), nullptr));
    std::fprintf(stderr, "wrote %s and %s\n", json_path.c_str(), png_path.c_str());
  }
}

}  // namespace

void add_regress_command(CLI::App& app) {
  auto o = std::make_shared<RegressOptions>();
  auto* cmd = app.add_subcommand(
      "regress", "Joint-position regression (paper Fig. 5): fine-tune a run's encoder or train from scratch, test MSE");
  cmd->add_option("--env", o->env_id, "Env id whose frames are labelled")->capture_default_str();
  auto* enc = cmd->add_option("--encoder", o->encoder,
                              "Run, checkpoint or encoder-run (`denoise pretrain`) directory whose encoder is fine-tuned");
  auto* scratch = cmd->add_flag("--scratch", o->scratch, "Train the encoder from random weights");
  enc->excludes(scratch);
  scratch->excludes(enc);
  cmd->add_option("--like", o->like,
                  "With --scratch: take this run's encoder architecture (and its policy for the data, as --encoder "
                  "RUN would), so the two are compared on the same frames");
  cmd->add_option("--preset", o->preset, "With --scratch and no --like: the architecture preset")
      ->check(CLI::IsMember({"paper", "quick", "debug"}))
      ->capture_default_str();
  cmd->add_option("--train-size", o->train_size, "Training frames")->required()->check(CLI::Range(int64_t{1}, int64_t{100000000}));
  cmd->add_option("--test-size", o->test_size, "Test frames (from other env seeds)")
      ->required()
      ->check(CLI::Range(int64_t{1}, int64_t{100000000}));
  cmd->add_option("--label-dims", o->label_dims, "Labels: K values of the env state (the first K by default)")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  cmd->add_option("--label-offset", o->label_offset, "Labels start at this state value")
      ->check(CLI::Range(0, 100000))
      ->capture_default_str();
  cmd->add_option("--steps", o->steps, "Training steps (minibatches)")->check(CLI::Range(int64_t{1}, int64_t{1} << 40))->capture_default_str();
  cmd->add_option("--eval-every", o->eval_every, "Test MSE every E steps")->check(CLI::Range(int64_t{1}, int64_t{1} << 40))->capture_default_str();
  cmd->add_option("--batch", o->batch, "Frames per minibatch")->check(CLI::Range(1, 100000))->capture_default_str();
  cmd->add_option("--hidden", o->hidden, "Units of the head's hidden layers")->check(CLI::Range(1, 100000))->capture_default_str();
  cmd->add_option("--lr", o->lr, "Adam learning rate")->check(CLI::PositiveNumber)->capture_default_str();
  cmd->add_option("--weight-decay", o->weight_decay, "Adam L2 weight decay (default: 3e-5 fine-tuning, 0 from scratch)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--frame-stride", o->frame_stride, "Keep every n-th frame of an episode")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  cmd->add_option("--frames", o->frames,
                  "Frames per sample: 1, or 3 for a pixel baseline's stack encoder (a single-frame encoder then sees "
                  "each frame, its features concatenated)")
      ->check(CLI::Range(1, 16))
      ->capture_default_str();
  cmd->add_flag("--no-agent-policy", o->no_agent_policy, "Collect with the two random policies only");
  cmd->add_option("--seed", o->seed, "Seed of the data, the initialisation and the minibatches")->capture_default_str();
  cmd->add_option("--threads", o->threads,
                  "Worker threads of the training (collection uses one); on a busy machine 2 threads measured 3x "
                  "slower than 1")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  cmd->add_flag("--json", o->json, "Print one JSON object");
  cmd->add_option("--out", o->out, "Write DIR/regress.json and DIR/regress.png");
  cmd->callback([o] { run_regress(*o); });
}

}  // namespace dn::cli
