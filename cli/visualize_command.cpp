// denoise visualize: what the signal and the noise latents see (algorithm.md §6). For each episode a
// video and a PNG strip of labelled panels: observation | reconstruction | the model family's decode
// views (dn_agent_decode_view). Denoised MDP: signal = Dec(x_t, y_0, z_0) | noise = Dec(x_0, y_t, z_t),
// the constants being the first step's posterior of the same episode; TIA: task stream | distractor
// stream | mask | distractor-only decoder (tia.md §11); Dreamer: observation | reconstruction.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <vector>

#include "cli/commands.h"
#include "cli/common.h"
#include "cli/episode.h"
#include "cli/panels.h"
#include "cli/video.h"

namespace dn::cli {
namespace {

struct VisualizeOptions {
  std::string run, env_id, out;
  int episodes = 3;
  uint64_t seed = 1841;
  int scale = 4;
  int strip_rows = 6;
};

std::vector<uint8_t> decode(const Agent& a, int32_t view, const std::vector<float>& x, const std::vector<float>& y,
                            const std::vector<float>& z, int64_t steps, size_t frame) {
  std::vector<uint8_t> images(static_cast<size_t>(steps) * frame);
  const float* yp = y.empty() ? nullptr : y.data();
  const float* zp = z.empty() ? nullptr : z.data();
  if (view < 0)
    check(dn_agent_decode(a.agent, x.data(), x.size(), yp, y.size(), zp, z.size(), static_cast<size_t>(steps),
                          images.data(), images.size()));
  else
    check(dn_agent_decode_view(a.agent, view, x.data(), x.size(), yp, y.size(), zp, z.size(), static_cast<size_t>(steps),
                               images.data(), images.size()));
  return images;
}

void run_visualize(const VisualizeOptions& o) {
  Agent a(o.run);
  const std::string env_id = o.env_id.empty() ? dn_agent_env_id(a.agent) : o.env_id;
  std::error_code ec;
  std::filesystem::create_directories(o.out, ec);
  if (ec) throw CliError("cannot create " + o.out + ": " + ec.message());
  const int W = a.info.obs_width, H = a.info.obs_height;
  const size_t frame = static_cast<size_t>(W) * H * a.info.obs_channels;
  const int64_t xd = a.info.x_feature_dim, yd = a.info.y_feature_dim, zd = a.info.z_feature_dim;
  for (int e = 0; e < o.episodes; ++e) {
    const uint64_t seed = o.seed + static_cast<uint64_t>(e);
    const Episode ep = play_episode(a, env_id, seed, DN_ACT_MODE);
    const int64_t T = ep.steps;
    std::vector<float> x(static_cast<size_t>(T * xd)), y(static_cast<size_t>(T * yd)), z(static_cast<size_t>(T * zd));
    dn_encode_params params;
    dn_encode_params_init(&params);
    params.seed = seed;
    check(dn_agent_encode_sequence(a.agent, ep.frames.data(), ep.frames.size(), ep.actions.data(), ep.actions.size(),
                                   static_cast<size_t>(T), &params, x.data(), x.size(), yd ? y.data() : nullptr,
                                   y.size(), zd ? z.data() : nullptr, z.size()));
    const std::vector<uint8_t> recon = decode(a, -1, x, y, z, T, frame);
    std::vector<std::vector<uint8_t>> views;
    for (int32_t v = 0; v < dn_agent_decode_view_count(a.agent); ++v) views.push_back(decode(a, v, x, y, z, T, frame));
    auto panels_at = [&](int64_t t, const std::string& obs_label) {
      std::vector<Panel> p{{ep.frames.data() + t * frame, obs_label}, {recon.data() + t * frame, "reconstruction"}};
      for (size_t v = 0; v < views.size(); ++v)
        p.push_back({views[v].data() + t * frame, dn_agent_decode_view_label(a.agent, static_cast<int32_t>(v))});
      return p;
    };
    char name[64];
    std::snprintf(name, sizeof name, "episode-%03d", e);
    const std::filesystem::path base = std::filesystem::path(o.out) / name;
    PanelLayout l;
    compose_panels(panels_at(0, "observation"), W, H, o.scale, 16, &l);
    {
      VideoFile video(base.string() + ".mp4", l.width, l.height, 30.0, 1);
      for (int64_t t = 0; t < T; ++t) video.write(compose_panels(panels_at(t, "observation"), W, H, o.scale, 16).data());
    }
    // the PNG: strips at evenly spaced steps, stacked
    const int rows = static_cast<int>(std::min<int64_t>(std::max(1, o.strip_rows), T));
    std::vector<uint8_t> png;
    for (int r = 0; r < rows; ++r) {
      const int64_t t = rows == 1 ? 0 : (T - 1) * r / (rows - 1);
      const std::vector<uint8_t> strip = compose_panels(panels_at(t, "observation t=" + std::to_string(t)), W, H,
                                                        o.scale, 16);
      png.insert(png.end(), strip.begin(), strip.end());
    }
    write_png(base.string() + ".png", png.data(), l.width, l.height * rows, 1);
    std::fprintf(stderr, "episode %d/%d (seed %llu, return %.1f): %s.mp4, %s.png (%d x %d)\n", e + 1, o.episodes,
                 static_cast<unsigned long long>(seed), ep.total_reward, base.string().c_str(), base.string().c_str(),
                 l.width, l.height);
  }
}

}  // namespace

void add_visualize_command(CLI::App& app) {
  auto o = std::make_shared<VisualizeOptions>();
  auto* cmd = app.add_subcommand("visualize", "Videos and PNG strips of what the signal and noise latents see");
  cmd->add_option("--run", o->run, "Run directory or checkpoint directory")->required();
  cmd->add_option("--env", o->env_id, "Play another env id (same action and image size)");
  cmd->add_option("--episodes", o->episodes, "Episodes")->check(CLI::Range(1, 1000))->capture_default_str();
  cmd->add_option("--seed", o->seed, "Seed of episode 0; episode i uses seed + i")->capture_default_str();
  cmd->add_option("--scale", o->scale, "Upscaling of each panel")->check(CLI::Range(1, 16))->capture_default_str();
  cmd->add_option("--strip-rows", o->strip_rows, "Time steps in each PNG strip")->check(CLI::Range(1, 100))->capture_default_str();
  cmd->add_option("--out", o->out, "Output directory (episode-NNN.mp4, episode-NNN.png)")->required();
  cmd->callback([o] { run_visualize(*o); });
}

}  // namespace dn::cli
