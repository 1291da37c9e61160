// The joint-position regression experiment (lib/regress/regress.h) on tiny setups: reacher_easy frames
// labelled with its 2 joint angles, the debug preset's small encoder, a few dozen steps.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include <unistd.h>

#include <opencv2/imgcodecs.hpp>

#include "agent/frame_stack.h"
#include "agent/policy_learner.h"
#include "analysis/plot.h"
#include "core/error.h"
#include "envs/registry.h"
#include "model/world_model.h"
#include "regress/regress.h"
#include "train/config.h"
#include "train/loaded_agent.h"
#include "train/networks.h"
#include "train/trainer.h"
#include "tests/common/status_of.h"

namespace fs = std::filesystem;
using namespace dn::analysis;

using dn::test::status_of;

namespace {

// A debug-preset run on reacher_easy with one training round, made once per process and removed at exit.
struct TempRun {
  std::string dir;
  ~TempRun() {
    std::error_code ec;
    fs::remove_all(dir, ec);
  }
};

const std::string& debug_run() {
  static const TempRun run{[] {
    const fs::path p = fs::temp_directory_path() / ("denoise_regress_test_" + std::to_string(::getpid()));
    fs::remove_all(p);
    dn::train::Config c = dn::train::Config::preset("debug");
    c.set("env.id=reacher_easy");
    dn::train::Trainer t(c, p.string(), 1);
    t.run(1001, {});  // a training round starts the second episode; runs stop at episode ends (2000)
    REQUIRE(t.updates() > 0);  // the encoder has been trained, not only initialised
    return p.string();
  }()};
  return run.dir;
}

RegressOptions tiny() {
  RegressOptions o;
  o.env_id = "reacher_easy";
  o.label_dims = 2;  // reacher's state starts with its two joint angles
  o.scratch = true;
  o.preset = "debug";
  o.train_size = 120;
  o.test_size = 60;
  o.steps = 60;
  o.eval_every = 20;
  o.batch = 16;
  o.seed = 3;
  return o;
}

}  // namespace

TEST_CASE("regress: labelled frames carry the env state, equal policy shares, and disjoint train/test seeds") {
  const LabelledFrames train = collect_labelled_frames("reacher_easy", 150, 0, 2, 5, 0, 7, nullptr);
  const LabelledFrames test = collect_labelled_frames("reacher_easy", 150, 0, 2, 5, 1, 7, nullptr);
  REQUIRE(train.count == 150);
  CHECK(train.height == 64);
  CHECK(train.frames.size() == 150u * 64 * 64 * 3);
  CHECK(train.labels.size() == 300u);
  // 101 frames per 500-step episode at stride 5: two episodes, one per random policy
  CHECK(train.env_seeds.size() == 2);
  int64_t per_policy[2] = {0, 0};
  for (int32_t p : train.policy) ++per_policy[p];
  CHECK(per_policy[0] == 101);
  CHECK(per_policy[1] == 49);
  for (uint64_t a : train.env_seeds)
    for (uint64_t b : test.env_seeds) CHECK(a != b);
  // the first frame of episode 0 is the reset frame of its seed, labelled with the state's first 2 values
  auto env = dn::envs::make_env("reacher_easy", train.env_seeds[0]);
  std::vector<uint8_t> obs(env->observation_size());
  env->reset(obs.data(), obs.size());
  std::vector<double> state(static_cast<size_t>(env->info().state_dim));
  env->state(state.data(), state.size());
  CHECK(std::memcmp(obs.data(), train.frames.data(), obs.size()) == 0);
  CHECK(train.labels[0] == static_cast<float>(state[0]));
  CHECK(train.labels[1] == static_cast<float>(state[1]));
  // an offset labels later state values: reacher's finger-to-target vector (state[2], state[3])
  const LabelledFrames offset = collect_labelled_frames("reacher_easy", 3, 2, 2, 5, 0, 7, nullptr);
  CHECK(std::memcmp(offset.frames.data(), train.frames.data(), offset.frames.size()) == 0);
  CHECK(offset.labels[0] == static_cast<float>(state[2]));
  CHECK(offset.labels[1] == static_cast<float>(state[3]));
  // labels vary: the arm moves
  double spread = 0;
  for (int64_t i = 0; i < train.count; ++i) spread = std::max(spread, std::fabs(double(train.labels[i * 2]) - train.labels[0]));
  CHECK(spread > 0.1);
}

TEST_CASE("regress: on a tiny setup the training MSE falls, and the curve has the evaluation points") {
  RegressOptions o = tiny();
  o.lr = 1e-3;  // a hundred steps must show learning
  o.steps = 120;
  o.eval_every = 40;
  const RegressResult r = run_regression(o);
  REQUIRE(r.curve.size() == 4);
  CHECK(r.curve[0].step == 0);
  CHECK(r.curve[3].step == 120);
  CHECK(std::isnan(r.curve[0].train_mse));
  CHECK(r.curve[3].train_mse < 0.7 * r.curve[1].train_mse);
  CHECK(r.final_train_mse < r.curve[1].train_mse);
  for (const auto& p : r.curve) CHECK(std::isfinite(p.test_mse));
  CHECK(r.final_test_mse == r.curve.back().test_mse);
  REQUIRE(r.final_test_mse_per_dim.size() == 2);
  CHECK((r.final_test_mse_per_dim[0] + r.final_test_mse_per_dim[1]) / 2 == doctest::Approx(r.final_test_mse));
  CHECK(r.baseline_test_mse > 0);
  CHECK(r.train_rows == 120);
  CHECK(r.test_rows == 60);
  CHECK(r.policies == 2);
  CHECK_FALSE(r.fine_tuned);
  CHECK(r.weight_decay == 0.0);  // from scratch: none (the paper's choice)
  CHECK(r.embedding_size == 32);  // the debug preset's encoder
  CHECK(r.head_parameters == (32 * 256 + 256) + (256 * 256 + 256) + (256 * 2 + 2));
}

TEST_CASE("regress: fine-tuning starts from the run's encoder weights; scratch does not") {
  const std::string run = debug_run();
  const auto agent = dn::train::LoadedAgent::load(run);
  RegressOptions o = tiny();
  o.scratch = false;
  o.encoder_run = run;
  const auto tuned = make_regression_net(o, agent.get(), 64);
  o.scratch = true;
  const auto scratch = make_regression_net(o, agent.get(), 64);
  CHECK(scratch->encoder()->parameter_count() == agent->nets->model->encoder().parameter_count());

  const LabelledFrames d = collect_labelled_frames("reacher_easy", 8, 0, 2, 5, 1, 1, nullptr);
  std::vector<float> images(static_cast<size_t>(8 * 3 * 64 * 64));
  dn::model::frames_to_model_input(d.frames.data(), 8, 64, images.data());
  dn::nn::Tape tape;
  const dn::nn::Shape shape{8, 3, 64, 64};
  const dn::nn::Var reference = agent->nets->model->encoder()(tape.constant(shape, images));
  const dn::nn::Var ours = tuned->features(tape.constant(shape, images));
  const dn::nn::Var random = scratch->features(tape.constant(shape, images));
  REQUIRE(ours.numel() == reference.numel());
  CHECK(std::memcmp(ours.data(), reference.data(), sizeof(float) * static_cast<size_t>(reference.numel())) == 0);
  CHECK(std::memcmp(random.data(), reference.data(), sizeof(float) * static_cast<size_t>(reference.numel())) != 0);
  CHECK(tuned->head().parameter_count() == scratch->head().parameter_count());

  // with an agent the mix has three policies in turn, equal shares
  const LabelledFrames mix = collect_labelled_frames("reacher_easy", 33, 0, 2, 50, 0, 1, agent.get());
  int64_t per_policy[3] = {0, 0, 0};
  for (int32_t p : mix.policy) ++per_policy[p];
  CHECK(per_policy[0] == 11);
  CHECK(per_policy[1] == 11);
  CHECK(per_policy[2] == 11);

  // the whole experiment: the same frames (the run's policy joins the mix in both), other curves
  o.steps = 5;
  o.eval_every = 5;
  o.train_size = 22;  // 2 episodes of 11 frames (the mix with the run's policy is checked above)
  o.test_size = 11;
  o.batch = 8;
  o.frame_stride = 50;
  o.scratch = false;
  const RegressResult a = run_regression(o);
  o.scratch = true;
  const RegressResult b = run_regression(o);
  CHECK(a.policies == 3);
  CHECK(b.policies == 3);
  CHECK(a.fine_tuned);
  CHECK_FALSE(b.fine_tuned);
  CHECK(a.weight_decay == 3e-5);
  CHECK(b.weight_decay == 0.0);
  CHECK(a.baseline_test_mse == b.baseline_test_mse);  // same test labels
  CHECK(a.curve[0].test_mse != b.curve[0].test_mse);
}

TEST_CASE("regress: bad options, too few state values and an image size other than the encoder's are refused") {
  std::string message;
  RegressOptions o = tiny();
  o.label_dims = 9;  // reacher's state has 8 values
  CHECK(status_of([&] { run_regression(o); }, &message) == DN_EINVAL);
  CHECK(message.find("reacher_easy has a state of 8 values, fewer than the 9 label dims") != std::string::npos);
  CHECK(status_of([&] { collect_labelled_frames("reacher_easy", 10, 0, 9, 5, 0, 0, nullptr); }) == DN_EINVAL);
  o.label_dims = 2;
  o.label_offset = 7;
  CHECK(status_of([&] { run_regression(o); }, &message) == DN_EINVAL);
  CHECK(message.find("fewer than the 2 label dims asked for from offset 7 (9 needed)") != std::string::npos);
  o.label_offset = -1;
  CHECK(status_of([&] { run_regression(o); }) == DN_EINVAL);

  const auto agent = dn::train::LoadedAgent::load(debug_run());
  o = tiny();
  o.scratch = false;
  o.encoder_run = debug_run();
  CHECK(status_of([&] { make_regression_net(o, agent.get(), 96); }, &message) == DN_EINVAL);
  CHECK(message.find("96x96 images, the encoder of") != std::string::npos);
  CHECK(message.find("takes 64x64") != std::string::npos);
  // the 96x96 desk (once registered) with the 64x64 run: refused before any frame is collected
  for (const auto& e : dn::envs::registered_envs()) {
    if (e.id != kRegressDefaultEnv) continue;
    o.env_id = e.id;
    CHECK(status_of([&] { run_regression(o); }, &message) == DN_EINVAL);
    CHECK(message.find("gives 96x96 images, the encoder of") != std::string::npos);
  }

  o = tiny();
  o.scratch = false;  // and no encoder run
  CHECK(status_of([&] { run_regression(o); }, &message) == DN_EINVAL);
  CHECK(message.find("encoder run") != std::string::npos);
  o = tiny();
  o.batch = 500;
  CHECK(status_of([&] { run_regression(o); }, &message) == DN_EINVAL);
  CHECK(message.find("larger than the training set") != std::string::npos);
  o = tiny();
  o.env_id = "no_such_env";
  CHECK(status_of([&] { run_regression(o); }) == DN_ENOTFOUND);
  o = tiny();
  o.encoder_run = "/nonexistent/run";
  o.scratch = false;
  CHECK(status_of([&] { run_regression(o); }) == DN_ENOTFOUND);
  o = tiny();
  o.eval_every = 0;
  CHECK(status_of([&] { run_regression(o); }) == DN_EINVAL);
}

TEST_CASE("regress: the same seed gives the same curve bytes; another seed another curve; progress can stop it") {
  RegressOptions o = tiny();
  o.steps = 20;
  o.eval_every = 10;
  o.train_size = 64;
  o.test_size = 32;
  const RegressResult a = run_regression(o), b = run_regression(o);
  REQUIRE(a.curve.size() == 3);
  REQUIRE(b.curve.size() == 3);
  CHECK(std::memcmp(a.curve.data(), b.curve.data(), sizeof(RegressPoint) * a.curve.size()) == 0);
  CHECK(a.final_train_mse == b.final_train_mse);
  // the frames are collected on one thread whatever the training's thread count: the same data
  o.threads = 2;
  const RegressResult t2 = run_regression(o);
  CHECK(t2.baseline_test_mse == a.baseline_test_mse);
  CHECK(t2.curve[0].test_mse == doctest::Approx(a.curve[0].test_mse).epsilon(1e-4));
  o.threads = 1;
  o.seed = 4;
  const RegressResult c = run_regression(o);
  CHECK(c.curve[2].test_mse != a.curve[2].test_mse);
  CHECK(c.baseline_test_mse != a.baseline_test_mse);  // other frames

  int calls = 0;
  CHECK(status_of([&] {
          run_regression(o, [&](const RegressProgress& p) {
            ++calls;
            return p.phase == 0;  // stop at the first evaluation point
          });
        }) == DN_EABORTED);
  CHECK(calls >= 3);  // collection of both sets, then the step-0 point
}

TEST_CASE("plot: a panel of named curves, on a log axis with non-positive points left out") {
  const fs::path dir = fs::temp_directory_path() / ("denoise_regress_plot_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string out = (dir / "curves.png").string();
  const std::vector<Curve> curves{{"test", {0, 10, 20, 30}, {1.0, 0.3, 0.1, 0.05}},
                                  {"train", {0, 10, 20, 30}, {NAN, 0.5, 0.0, 0.02}}};
  write_curves_plot(curves, "MSE", "training steps", true, out, 600, 400);
  REQUIRE(fs::exists(out));
  const cv::Mat img = cv::imread(out);
  CHECK(img.cols == 600);
  CHECK(img.rows == 400);
  // the first curve's colour (BGR 200, 110, 30) is drawn
  int coloured = 0;
  for (int r = 0; r < img.rows; ++r)
    for (int c = 0; c < img.cols; ++c) {
      const cv::Vec3b v = img.at<cv::Vec3b>(r, c);
      coloured += v[0] > 150 && v[1] > 80 && v[1] < 140 && v[2] < 70;
    }
  CHECK(coloured > 50);
  CHECK(status_of([&] { write_curves_plot({}, "t", "x", false, out); }) == DN_EINVAL);
  CHECK(status_of([&] { write_curves_plot({{"bad", {0, 1}, {1}}}, "t", "x", false, out); }) == DN_EINVAL);
  CHECK(status_of([&] { write_curves_plot(curves, "t", "x", false, "/nonexistent/dir/x.png"); }) == DN_EIO);
  fs::remove_all(dir);
}

TEST_CASE("regress: samples of 3 frames hold the frames before each kept one, the reset frame repeated") {
  const LabelledFrames one = collect_labelled_frames("reacher_easy", 12, 0, 2, 1, 0, 4, nullptr);
  dn::analysis::FrameSampling sampling;
  sampling.frames = 3;
  const LabelledFrames three = collect_labelled_frames("reacher_easy", 12, 0, 2, 1, 0, 4, nullptr, {}, sampling);
  REQUIRE(three.stack == 3);
  REQUIRE(three.frames.size() == 3 * one.frames.size());
  const size_t F = 64 * 64 * 3;
  const auto frame = [&](const LabelledFrames& d, int64_t sample, int k) { return d.frames.data() + (sample * d.stack + k) * F; };
  CHECK(three.labels == one.labels);  // the labels of the last frame
  for (int64_t i = 0; i < 12; ++i) {
    CHECK(std::memcmp(frame(three, i, 2), frame(one, i, 0), F) == 0);  // the last frame is the kept one
    if (i == 0) {
      CHECK(std::memcmp(frame(three, 0, 0), frame(one, 0, 0), F) == 0);  // the reset frame fills the stack
      CHECK(std::memcmp(frame(three, 0, 1), frame(one, 0, 0), F) == 0);
    } else {
      CHECK(std::memcmp(frame(three, i, 1), frame(one, i - 1, 0), F) == 0);  // stride 1: the previous step
      CHECK(std::memcmp(frame(three, i, 0), frame(one, std::max<int64_t>(i - 2, 0), 0), F) == 0);
    }
  }
  // a stride of 5: the frames before a kept frame are rendered too, the kept frames the same as with 1
  const LabelledFrames strided1 = collect_labelled_frames("reacher_easy", 4, 0, 2, 5, 0, 4, nullptr);
  const LabelledFrames strided3 = collect_labelled_frames("reacher_easy", 4, 0, 2, 5, 0, 4, nullptr, {}, sampling);
  for (int64_t i = 0; i < 4; ++i) CHECK(std::memcmp(frame(strided3, i, 2), frame(strided1, i, 0), F) == 0);
  CHECK(std::memcmp(frame(strided3, 1, 1), frame(strided3, 1, 2), F) != 0);  // the arm moved in between
}

TEST_CASE("regress: a single-frame encoder on 3 frames concatenates its features of each") {
  RegressOptions o = tiny();
  o.frames = 3;
  const auto net = make_regression_net(o, nullptr, 64);
  REQUIRE(net->encoder() != nullptr);
  CHECK(net->embedding_size() == 3 * 32);
  CHECK(net->head().parameter_count() == (96 * 256 + 256) + (256 * 256 + 256) + (256 * 2 + 2));
  dn::analysis::FrameSampling sampling;
  sampling.frames = 3;
  const LabelledFrames d = collect_labelled_frames("reacher_easy", 4, 0, 2, 1, 0, 4, nullptr, {}, sampling);
  std::vector<float> input(static_cast<size_t>(4 * net->input_size())), frame(3 * 64 * 64);
  net->to_input(d.frames.data(), 4, input.data());
  dn::nn::Tape tape;
  const dn::nn::Var f = net->features(tape.constant(net->input_shape(4), input));
  REQUIRE(f.shape() == dn::nn::Shape{4, 96});
  for (int64_t i = 0; i < 4; ++i)
    for (int k = 0; k < 3; ++k) {
      dn::model::frames_to_model_input(d.frames.data() + (i * 3 + k) * 64 * 64 * 3, 1, 64, frame.data());
      const dn::nn::Var e = (*net->encoder())(tape.constant(dn::nn::Shape{1, 3, 64, 64}, frame));
      for (int j = 0; j < 32; ++j)  // a batch of 12 frames against one: other GEMM blockings, equal to rounding
        CHECK(f.data()[i * 96 + k * 32 + j] == doctest::Approx(e.data()[j]).epsilon(1e-4).scale(1.0));
    }
  o.steps = 10;
  o.eval_every = 5;
  const RegressResult r = run_regression(o);
  CHECK(r.embedding_size == 96);
  CHECK(std::isfinite(r.final_test_mse));
}

TEST_CASE("regress: a pixel baseline's stack encoder is fine-tuned from its run, on its renders") {
  const fs::path dir = fs::temp_directory_path() / ("denoise_regress_curl_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  {
    dn::train::Config c = dn::train::Config::preset("debug");
    c.set("env.id=reacher_easy");
    c.apply_model_variant("curl", "debug");
    dn::train::Trainer t(c, dir.string(), 1);
    t.run(1001, {});
    REQUIRE(t.updates() > 0);
  }
  const auto agent = dn::train::LoadedAgent::load(dir.string());
  RegressOptions o = tiny();
  o.scratch = false;
  o.encoder_run = dir.string();
  o.frames = 3;
  const int S = agent->env_info.obs_height;  // the run's render size (its crops are smaller)
  const auto tuned = make_regression_net(o, agent.get(), S);
  CHECK(tuned->encoder() == nullptr);
  CHECK(tuned->embedding_size() == agent->nets->policy->observation_feature_size());
  o.scratch = true;
  const auto scratch = make_regression_net(o, agent.get(), S);
  dn::analysis::FrameSampling sampling;
  sampling.frames = 3;
  sampling.image_size = S;
  const LabelledFrames d = collect_labelled_frames("reacher_easy", 4, 0, 2, 5, 1, 1, nullptr, {}, sampling);
  REQUIRE(d.height == S);
  std::vector<float> input(static_cast<size_t>(4 * tuned->input_size()));
  tuned->to_input(d.frames.data(), 4, input.data());
  // the input is the acting side's stack: frames oldest first, channel-major
  std::vector<uint8_t> stack(static_cast<size_t>(9 * S * S));
  dn::agent::stack_episode_frames(d.frames.data(), 2, 3, S, S, stack.data());  // sample 0: frames 0..2
  for (size_t k = 0; k < stack.size(); ++k) REQUIRE(input[k] == static_cast<float>(stack[k]));
  dn::nn::Tape tape;
  const dn::nn::Var reference = agent->nets->policy->observation_features(tape.constant(tuned->input_shape(4), input));
  const dn::nn::Var ours = tuned->features(tape.constant(tuned->input_shape(4), input));
  const dn::nn::Var random = scratch->features(tape.constant(scratch->input_shape(4), input));
  REQUIRE(ours.numel() == reference.numel());
  CHECK(std::memcmp(ours.data(), reference.data(), sizeof(float) * static_cast<size_t>(reference.numel())) == 0);
  CHECK(std::memcmp(random.data(), reference.data(), sizeof(float) * static_cast<size_t>(reference.numel())) != 0);
  // the stack depth must be the run's
  o.frames = 1;
  CHECK(status_of([&] { make_regression_net(o, agent.get(), S); }) == DN_EINVAL);
  o.frames = 3;
  o.scratch = false;
  o.steps = 6;
  o.eval_every = 3;
  o.train_size = 24;
  o.test_size = 12;
  o.batch = 8;
  const RegressResult r = run_regression(o);
  CHECK(r.fine_tuned);
  CHECK(r.policies == 2);  // a pixel learner's policy does not join the mix
  CHECK(r.image_size == S);
  CHECK(r.embedding_size == agent->nets->policy->observation_feature_size());
  CHECK(r.encoder_parameters == [&] {
    int64_t n = 0;
    for (const auto* p : agent->nets->policy->observation_feature_parameters()) n += p->value.numel();
    return n;
  }());
  CHECK(std::isfinite(r.final_test_mse));
  std::error_code ec;
  fs::remove_all(dir, ec);
}
