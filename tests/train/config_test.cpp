#include <doctest/doctest.h>

#include <tuple>

#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "core/error.h"
#include "train/config.h"
#include "tests/common/status_of.h"

using dn::test::status_of;
using dn::train::Config;

namespace {
std::string message_of(auto&& f) {
  try {
    f();
  } catch (const dn::Error& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST_CASE("config: paper preset holds the official defaults") {
  const Config c = Config::preset("paper");
  CHECK(c.get_int("model.x.belief_size") == 120);
  CHECK(c.get_int("model.x.state_size") == 20);
  CHECK(c.get_int("model.y.belief_size") == 120);
  CHECK(c.get_int("model.z.state_size") == 0);
  CHECK(c.get_float("model.kl.beta_y") == 0.25);
  CHECK(c.get_float("model.kl.free_nats_x") == 3.0);
  CHECK(c.get_float("model.lr") == 6e-4);
  CHECK(c.get_float("model.adam_eps") == 1e-7);
  CHECK(c.get_float("policy.actor_lr") == 8e-5);
  CHECK(c.get_int("policy.horizon") == 15);
  CHECK(c.get_int("train.batch_size") == 50);
  CHECK(c.get_int("train.chunk_length") == 50);
  CHECK(c.get_int("train.interval") == 1000);
  CHECK(c.get_int("train.iterations") == 100);
  CHECK(c.get_int("train.prefill_steps") == 5000);
  CHECK(c.get_float("train.exploration_noise") == 0.3);
  CHECK(c.get_string("model.kind") == "denoised");
  c.validate();
}

TEST_CASE("config: presets differ where documented, and unknown presets are errors") {
  CHECK(Config::preset("quick").get_int("train.batch_size") < 50);
  CHECK(Config::preset("quick").get_int("train.episode_length") == 100);
  CHECK(Config::preset("paper").get_int("train.episode_length") == 0);
  CHECK(Config::preset("debug").get_int("model.x.belief_size") < 120);
  Config::preset("debug").validate();
  Config::preset("quick").validate();
  CHECK(status_of([] { Config::preset("fast"); }) == DN_EINVAL);
  CHECK(message_of([] { Config::preset("fast"); }).find("paper, quick, debug") != std::string::npos);
}

TEST_CASE("config: -1 KL weights resolve to the paper's per-environment choice") {
  auto resolved = [](const std::string& env) {
    Config c = Config::preset("quick");
    c.set("env.id", env);
    c.resolve_env_defaults();
    c.validate();
    return std::vector<double>{c.get_float("model.kl.alpha"), c.get_float("model.kl.beta_y"), c.get_float("model.kl.beta_z")};
  };
  CHECK(Config::preset("quick").get_float("model.kl.beta_y") == -1.0);
  CHECK(resolved("reacher_easy") == std::vector<double>{1, 1, 1});  // noiseless: beta 1 (Table 11)
  CHECK(resolved("reacher_easy_video_background") == std::vector<double>{1, 0.25, 0.25});
  CHECK(resolved("cheetah_run_video_background") == std::vector<double>{1, 0.125, 0.125});
  CHECK(resolved("walker_walk_video_background_camera_jitter") == std::vector<double>{1, 0.5, 0.5});
  CHECK(resolved("cheetah_run_video_background_noisy_sensor") == std::vector<double>{1, 0.25, 0.25});
  CHECK(resolved("desk_tv_green_hue_noisy") == std::vector<double>{2, 0.125, 0.125});
  // An explicit value stays; the paper preset keeps the official default 0.25.
  Config c = Config::preset("quick");
  c.set("model.kl.beta_y=0.5");
  c.resolve_env_defaults();
  CHECK(c.get_float("model.kl.beta_y") == 0.5);
  CHECK(c.get_float("model.kl.beta_z") == 1.0);
  Config paper = Config::preset("paper");
  paper.resolve_env_defaults();
  CHECK(paper.get_float("model.kl.beta_y") == 0.25);
  // No paper value for an env, or a negative weight other than -1: errors naming the key.
  Config unknown = Config::preset("quick");
  unknown.set("env.id=\"some_new_env\"");
  CHECK(message_of([&] { unknown.resolve_env_defaults(); }).find("model.kl.alpha") != std::string::npos);
  Config negative = Config::preset("paper");
  negative.set("model.kl.beta_y=-0.5");
  CHECK(message_of([&] { negative.validate(); }).find("model.kl.beta_y") != std::string::npos);
}

TEST_CASE("config: quick's conv nets resolve per env: ELU, channel norm and depth 16 in front of a video") {
  auto resolved = [](const std::string& env) {
    Config c = Config::preset("quick");
    c.set("env.id", env);
    c.resolve_env_defaults();
    c.validate();
    c.require_resolved();
    return std::tuple{c.get_int("model.cnn_depth"), c.get_string("model.cnn_activation"), c.get_string("model.cnn_norm")};
  };
  CHECK(resolved("reacher_easy") == std::tuple{int64_t{8}, std::string("relu"), std::string("none")});
  CHECK(resolved("desk_tv_green_hue_noisy") == std::tuple{int64_t{8}, std::string("relu"), std::string("none")});
  for (const char* env : {"reacher_easy_video_background", "cheetah_run_video_background_noisy_sensor",
                          "walker_walk_video_background_camera_jitter"})
    CHECK(resolved(env) == std::tuple{int64_t{16}, std::string("elu"), std::string("channel")});
  // Explicit values stay; the paper preset has fixed nets; unresolved values cannot build networks.
  Config c = Config::preset("quick");
  c.set("env.id", "reacher_easy_video_background");
  c.set("model.cnn_depth=8");
  c.set("model.cnn_norm=none");
  c.resolve_env_defaults();
  CHECK(c.get_int("model.cnn_depth") == 8);
  CHECK(c.get_string("model.cnn_norm") == "none");
  CHECK(c.get_string("model.cnn_activation") == "elu");
  Config paper = Config::preset("paper");
  paper.set("env.id", "reacher_easy_video_background");
  paper.resolve_env_defaults();
  CHECK(paper.get_int("model.cnn_depth") == 32);
  CHECK(paper.get_string("model.cnn_activation") == "relu");
  CHECK(message_of([] { Config::preset("quick").require_resolved(); }).find("model.cnn_depth") != std::string::npos);
  Config zero = Config::preset("quick");
  zero.set("model.cnn_depth=0");
  CHECK(message_of([&] { zero.validate(); }).find("model.cnn_depth") != std::string::npos);

  // x's free nats: 1 for Denoised MDP with a video background under quick; 3 (the official value) on
  // noiseless envs, for Dreamer and TIA's own key, and in the paper preset; an explicit value stays.
  auto free_nats = [](const std::string& env, const char* model, const char* preset = "quick") {
    Config q = Config::preset(preset);
    q.set("env.id", env);
    if (model) q.apply_model_variant(model, preset);
    q.resolve_env_defaults();
    q.validate();
    q.require_resolved();
    return q.get_float("model.kl.free_nats_x");
  };
  CHECK(free_nats("reacher_easy_video_background", nullptr) == 1.0);
  CHECK(free_nats("cheetah_run_video_background_camera_jitter", "denoised") == 1.0);
  CHECK(free_nats("reacher_easy", nullptr) == 3.0);
  CHECK(free_nats("desk_tv_green_hue_noisy", nullptr) == 3.0);
  CHECK(free_nats("reacher_easy_video_background", "dreamer") == 3.0);
  CHECK(free_nats("reacher_easy_video_background", nullptr, "paper") == 3.0);
  Config set = Config::preset("quick");
  set.set("env.id", "reacher_easy_video_background");
  set.set("model.kl.free_nats_x=2");
  set.resolve_env_defaults();
  CHECK(set.get_float("model.kl.free_nats_x") == 2.0);
  Config negative = Config::preset("quick");
  CHECK(message_of([&] {
          negative.set("model.kl.free_nats_x=-0.5");
          negative.validate();
        }).find("model.kl.free_nats_x") != std::string::npos);
}

TEST_CASE("config: dreamer variant") {
  Config c = Config::preset("paper");
  c.apply_model_variant("dreamer");
  CHECK(c.get_int("model.x.belief_size") == 200);
  CHECK(c.get_int("model.x.state_size") == 30);
  CHECK(c.get_int("model.y.belief_size") == 0);
  CHECK(c.get_int("model.y.state_size") == 0);
  c.validate();
  CHECK(status_of([&] { c.apply_model_variant("planet"); }) == DN_EINVAL);
}

TEST_CASE("config: tia variant: the paper's TIA widths, no z; its loss weights resolve per env (tia.md §0, §9.2, §10)") {
  Config c = Config::preset("paper");
  c.set("model.z.belief_size=16");
  c.set("model.z.state_size=4");
  c.apply_model_variant("tia", "paper");
  CHECK(c.get_string("model.kind") == "tia");
  CHECK(c.get_int("model.embedding_size") == 490);
  CHECK(c.get_int("model.decoder_hidden") == 490);
  CHECK(c.get_int("model.cnn_depth") == 24);
  CHECK(c.get_int("model.z.state_size") == 0);
  CHECK(c.get_int("model.x.belief_size") == 120);
  CHECK(c.get_int("model.y.state_size") == 20);
  CHECK(c.get_int("model.tia.reward_opt_iters") == 20);
  c.validate();
  Config dmc = c, desk = c;
  dmc.set("env.id=cheetah_run_video_background");
  dmc.resolve_env_defaults();
  CHECK(dmc.get_float("model.tia.adversarial_scale") == 20000.0);
  CHECK(dmc.get_float("model.tia.distractor_recon_scale") == 1.5);
  desk.set("env.id=desk_tv_green_hue_noisy");
  desk.resolve_env_defaults();
  CHECK(desk.get_float("model.tia.adversarial_scale") == 25000.0);
  CHECK(desk.get_float("model.tia.distractor_recon_scale") == 2.0);
  // quick keeps its widths; a TIA without a distractor latent is refused
  Config q = Config::preset("quick");
  q.apply_model_variant("tia", "quick");
  CHECK(q.get_int("model.embedding_size") == 256);
  q.set("model.y.belief_size=0");
  q.set("model.y.state_size=0");
  CHECK(status_of([&] { q.validate(); }) == DN_EINVAL);
}

TEST_CASE("config: pixel baselines: paper keeps the official encoders and batches; quick halves the conv width, an eighth of the batch (>= 32)") {
  auto resolved = [](const char* model, const char* preset) {
    Config c = Config::preset(preset);
    c.set("env.id", "reacher_easy");
    c.apply_model_variant(model, preset);
    c.resolve_env_defaults();
    c.validate();
    c.require_resolved();
    return c;
  };
  for (const std::string model : {"curl", "dbc", "pisac"}) {
    CAPTURE(model);
    const char* m = model.c_str();
    CHECK(resolved(m, "quick").get_int("env.action_repeat") == (model == "dbc" ? 2 : 4));
    CHECK(resolved(m, "paper").get_int("policy.pixel.conv_filters") == 32);
    CHECK(resolved(m, "quick").get_int("policy.pixel.conv_filters") == 16);
    CHECK(resolved(m, "quick").get_int("policy.pixel.hidden") == 256);
  }
  CHECK(resolved("curl", "paper").get_int("train.batch_size") == 512);
  CHECK(resolved("dbc", "paper").get_int("train.batch_size") == 128);
  CHECK(resolved("pisac", "paper").get_int("train.batch_size") == 256);
  CHECK(resolved("curl", "quick").get_int("train.batch_size") == 64);
  CHECK(resolved("dbc", "quick").get_int("train.batch_size") == 32);
  CHECK(resolved("pisac", "quick").get_int("train.batch_size") == 32);
}

TEST_CASE("config: key=value settings are typed and checked, errors name the key") {
  Config c = Config::preset("paper");
  c.set("model.kl.beta_y=0.125");
  CHECK(c.get_float("model.kl.beta_y") == 0.125);
  c.set("train.batch_size", "16");
  CHECK(c.get_int("train.batch_size") == 16);
  c.set("model.z.prior_uses_y=false");
  CHECK_FALSE(c.get_bool("model.z.prior_uses_y"));
  c.set("model.lr=1");  // an integer literal for a number key
  CHECK(c.get_float("model.lr") == 1.0);
  CHECK(message_of([&] { c.set("model.kl.beta_q=1"); }).find("model.kl.beta_q") != std::string::npos);
  CHECK(message_of([&] { c.set("model.kl.beta_q=1"); }).find("model.kl.beta_y") != std::string::npos);  // lists the section
  CHECK(message_of([&] { c.set("train.batch_size=ten"); }).find("train.batch_size") != std::string::npos);
  CHECK(status_of([&] { c.set("train.batch_size=1.5"); }) == DN_EINVAL);
  CHECK(status_of([&] { c.set("train.batch_size=0"); }) == DN_EINVAL);
  CHECK(message_of([&] { c.set("model.kl.beta_y=2"); }).find("outside") != std::string::npos);
  CHECK(status_of([&] { c.set("model.kl.beta_y=nan"); }) == DN_EINVAL);
  CHECK(status_of([&] { c.set("model.kind=planet"); }) == DN_EINVAL);
  CHECK(status_of([&] { c.set("no_equals_sign"); }) == DN_EINVAL);
  CHECK(c.get_int("train.batch_size") == 16);  // failed settings change nothing
}

TEST_CASE("config: cross-key checks") {
  Config c = Config::preset("paper");
  c.set("model.kl.beta_x=0.5");
  c.set("model.kl.beta_free_nats_x=0.75");
  CHECK(message_of([&] { c.validate(); }).find("beta_free_nats_x") != std::string::npos);
  Config d = Config::preset("paper");
  d.set("model.y.state_size=0");
  CHECK(status_of([&] { d.validate(); }) == DN_EINVAL);
}

TEST_CASE("config: TOML files merge with nested tables or dotted keys; errors name file and key") {
  Config c = Config::preset("paper");
  c.merge_toml("[model.kl]\nbeta_y = 0.5\n[train]\nbatch_size = 8\n", "a.toml");
  CHECK(c.get_float("model.kl.beta_y") == 0.5);
  CHECK(c.get_int("train.batch_size") == 8);
  c.merge_toml("model.x.belief_size = 64\nenv.id = \"reacher_easy_video_background\"\n", "b.toml");
  CHECK(c.get_int("model.x.belief_size") == 64);
  CHECK(c.get_string("env.id") == "reacher_easy_video_background");
  CHECK(message_of([&] { c.merge_toml("[model]\nbogus = 1\n", "c.toml"); }).find("model.bogus") != std::string::npos);
  CHECK(message_of([&] { c.merge_toml("train.batch_size = \"big\"\n", "d.toml"); }).find("d.toml") != std::string::npos);
  CHECK(status_of([&] { c.merge_toml("train.batch_size = = 3\n", "e.toml"); }) == DN_EFORMAT);
  CHECK(message_of([&] { c.merge_toml("train.batch_size = = 3\n", "e.toml"); }).find("e.toml:1") != std::string::npos);
  CHECK(status_of([&] { c.merge_toml_file("/nonexistent/config.toml"); }) == DN_ENOTFOUND);
  // A retired key: older runs' fp32 still loads; bf16 is refused with the reason.
  const Config before = c;
  c.merge_toml("[nn]\nprecision = \"fp32\"\n", "old_run.toml");
  CHECK(c.to_toml() == before.to_toml());
  CHECK(message_of([&] { c.merge_toml("nn.precision = \"bf16\"\n", "f.toml"); }).find("no longer supported") !=
        std::string::npos);
}

TEST_CASE("config: to_toml round-trips exactly, and differences name the keys") {
  Config c = Config::preset("quick");
  c.set("model.kl.beta_y=0.1");
  c.set("env.id=reacher_easy_video_background");
  const std::string text = c.to_toml();
  Config back = Config::preset("debug");  // every key is overwritten by the file
  back.merge_toml(text, "config.toml");
  CHECK(back.to_toml() == text);
  CHECK(back.differences(c).empty());
  back.set("train.batch_size=3");
  const auto diffs = back.differences(c);
  REQUIRE(diffs.size() == 1);
  CHECK(diffs[0].find("train.batch_size") == 0);
}

TEST_CASE("config: TOML with non-ASCII outside strings is refused before toml++ parses it (fuzz regression)") {
  // tests/fuzz/regressions/config-unreachable.toml: U+0356 in a bare key drove Debian's toml++ to
  // __builtin_unreachable() (UBSan: "execution reached an unreachable program point").
  const std::string crash = "mod_el.kl.beta_y=0.5\ntrain.batch_size=8\nenv\xcd\x96" "d=cheetah_run_video_background\n"
                            "model.kind=ti\xba" "a\n";
  Config c = Config::preset("debug");
  CHECK(status_of([&] { c.merge_toml(crash, "crash.toml"); }) == DN_EFORMAT);
  CHECK(message_of([&] { c.merge_toml(crash, "crash.toml"); }).find("crash.toml:3:4: a non-ASCII character") !=
        std::string::npos);
  // Non-ASCII inside strings (all four kinds) and comments is TOML and stays accepted.
  Config ok = Config::preset("debug");
  ok.merge_toml("# caf\xc3\xa9\nmodel.kind = \"denoised\" # \xe2\x82\xac\n[env]\nid = 'reacher_easy'\n"
                "# \"\"\" '''\n[test]\npolicy = \"mean\"\n",
                "ok.toml");
  CHECK(ok.get_string("model.kind") == "denoised");
  CHECK(ok.get_string("env.id") == "reacher_easy");
  CHECK(status_of([&] { ok.merge_toml("model.kind = \"d\xc3\xa9noised\"\n", "s.toml"); }) == DN_EINVAL);  // a bad value, not a parse error
  CHECK(status_of([&] { ok.merge_toml("x = \"\"\"a \\\"\"\" \xc3\xa9\"\"\"\n", "m.toml"); }) != DN_EFORMAT);
  // In a basic string the character reaches the value unchanged (toml++ sees it as a \u escape).
  CHECK(message_of([&] { ok.merge_toml("model.kind = \"d\xc3\xa9noised\"\n", "s.toml"); }).find("d\xc3\xa9noised") !=
        std::string::npos);
  CHECK(ok.get_string("model.kind") == "denoised");
}

TEST_CASE("config: toml++ is handed only ASCII, whatever the quoting (fuzz regression)") {
  // tests/fuzz/regressions/config-unreachable-quotes.toml: a run of seven quotes, then U+0356, which the
  // first check took to be inside a literal string while toml++ did not: UBSan's "unreachable program
  // point" in toml++'s is_non_ascii_horizontal_whitespace again. Such text is now refused.
  const std::string crash("modeL.kl.beta_y=0.'''''''mv\xcd\x96" "d=\0\0\0Ytah_ru\xcd.beta_y\n", 44);
  Config c = Config::preset("debug");
  CHECK(status_of([&] { c.merge_toml(crash, "crash.toml"); }) == DN_EFORMAT);
  const std::pair<std::string, std::string> refused[] = {
      {"a = 'caf\xc3\xa9'\n", "literal"},  // literal strings cannot hold an escape
      {"a = '''caf\xc3\xa9'''\n", "literal"},
      {"a = \"\\\xc3\xa9\"\n", "backslash before a non-ASCII"},
      {"a = \"\xc3\"\n", "not valid UTF-8"},          // a lead byte without its continuation
      {"a = \"\xed\xa0\x80\"\n", "not valid UTF-8"},  // a surrogate
      {"a = \"\xc0\xaf\"\n", "not valid UTF-8"},      // an overlong '/'
      {"\xc2\xa0" "a = 1\n", "outside a string"},     // U+00A0 as bare whitespace
  };
  for (const auto& [text, expected] : refused) {
    INFO(text);
    CHECK(status_of([&] { c.merge_toml(text, "t.toml"); }) == DN_EFORMAT);
    CHECK(message_of([&] { c.merge_toml(text, "t.toml"); }).find(expected) != std::string::npos);
  }
  // Multi-line strings end at the last of up to five quotes (parsed: the value is refused, not the text);
  // what follows is bare text again.
  Config ok = Config::preset("debug");
  ok.merge_toml("# \xe2\x82\xac\n[test]\npolicy = \"mean\" # \xf0\x9f\x98\x80\n", "ok.toml");
  CHECK(ok.get_string("test.policy") == "mean");
  CHECK(status_of([&] { ok.merge_toml("test.policy = \"\"\"m\xc3\xa9\"\"\"\"\"\n", "t.toml"); }) == DN_EINVAL);
  CHECK(status_of([&] { ok.merge_toml("x = \"\"\"a\"\"\"\xc3\xa9\n", "t.toml"); }) == DN_EFORMAT);
}

TEST_CASE("config: a table header of more than two brackets is a parse error (fuzz regression)") {
  // tests/fuzz/regressions/config-assert-brackets.toml stopped the fuzz build at a toml++ debug
  // assertion; the release library (as the product links it) reports the error.
  Config c = Config::preset("debug");
  const std::string text = "[[[[[[[[kground\nckgroun3d\nmodeca\n";
  CHECK(status_of([&] { c.merge_toml(text, "b.toml"); }) == DN_EFORMAT);
  CHECK(message_of([&] { c.merge_toml(text, "b.toml"); }).find("b.toml:1:3") != std::string::npos);
}
