// denoise visualize: what the signal and the noise latents see (algorithm.md §6). For each episode a
// video and a PNG strip of labelled panels: observation | reconstruction | signal = Dec(x_t, y_0, z_0)
// | noise = Dec(x_0, y_t, z_t), the constants being the first step's posterior of the same episode.
// Dreamer runs have one latent: observation | reconstruction.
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

// Rows of `part` features with every row replaced by row 0 (the first step's posterior).
std::vector<float> first_row_repeated(const std::vector<float>& f, int64_t steps, int64_t dim) {
  std::vector<float> out(f.size());
  for (int64_t t = 0; t < steps; ++t) std::copy(f.begin(), f.begin() + dim, out.begin() + t * dim);
  return out;
}

std::vector<uint8_t> decode(const Agent& a, const std::vector<float>& x, const std::vector<float>& y,
                            const std::vector<float>& z, int64_t steps, size_t frame) {
  std::vector<uint8_t> images(static_cast<size_t>(steps) * frame);
  check(dn_agent_decode(a.agent, x.data(), x.size(), y.empty() ? nullptr : y.data(), y.size(),
                        z.empty() ? nullptr : z.data(), z.size(), static_cast<size_t>(steps), images.data(),
                        images.size()));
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
  const bool denoised = yd > 0 || zd > 0;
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
    const std::vector<uint8_t> recon = decode(a, x, y, z, T, frame);
    std::vector<uint8_t> signal, noise;
    std::string signal_label = "signal x_t", noise_label = "noise x_0";
    if (denoised) {
      signal = decode(a, x, first_row_repeated(y, T, yd), first_row_repeated(z, T, zd), T, frame);
      noise = decode(a, first_row_repeated(x, T, xd), y, z, T, frame);
      signal_label += yd ? ", y_0" : "", signal_label += zd ? ", z_0" : "";
      noise_label += yd ? ", y_t" : "", noise_label += zd ? ", z_t" : "";
    }
    auto panels_at = [&](int64_t t, const std::string& obs_label) {
      std::vector<Panel> p{{ep.frames.data() + t * frame, obs_label}, {recon.data() + t * frame, "reconstruction"}};
      if (denoised) {
        p.push_back({signal.data() + t * frame, signal_label});
        p.push_back({noise.data() + t * frame, noise_label});
      }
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
