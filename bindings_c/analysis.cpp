// C glue of denoise/analysis.h: encoding, decoding, ridge probes and plots.
#include "denoise/analysis.h"

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "analysis/encode.h"
#include "analysis/plot.h"
#include "analysis/probe.h"
#include "bindings_c/agent_handle.h"
#include "agent/acting.h"
#include "bindings_c/guard.h"
#include "bindings_c/struct_abi.h"

using dn::capi::check_buffer;
using dn::capi::guard;
using dn::capi::require;

namespace {

// The agent's world model; throws DN_EINVAL for NULL or a state agent.
const dn::model::WorldModelFamily& world_model(const dn_agent* agent) {
  require(agent, "agent");
  if (!agent->impl->nets->model)
    dn::fail(DN_EINVAL, "this agent has no world model (model.kind = " + agent->impl->config.get_string("model.kind") +
                            ", a model-free learner): nothing to encode or decode");
  return *agent->impl->nets->model;
}

// The x, y, z arrays of a decode call (feature groups 0, 1, 2) checked and put side by side in rows of
// all groups, as the family decodes them; images checked for count frames.
std::vector<float> feature_rows(const dn_agent* agent, const dn::model::WorldModelFamily& model, const float* x, size_t x_n,
                                const float* y, size_t y_n, const float* z, size_t z_n, size_t count, const uint8_t* images,
                                size_t images_size) {
  require(x, "x");
  require(images, "images");
  if (count == 0) dn::fail(DN_EINVAL, "count is 0");
  const auto& a = *agent->impl;
  const size_t frame = static_cast<size_t>(a.env_info.obs_height) * a.env_info.obs_width * a.env_info.obs_channels;
  const auto& groups = model.feature_groups();
  const float* parts[3] = {x, y, z};
  const size_t part_n[3] = {x_n, y_n, z_n};
  const char* names[3] = {"x", "y", "z"};
  const size_t F = static_cast<size_t>(model.feature_size());
  for (size_t g = 0; g < 3 && g < groups.size(); ++g) {
    const size_t n = static_cast<size_t>(groups[g].size);
    require(parts[g], (std::string(names[g]) + " (the agent has a " + names[g] + " part)").c_str());
    check_buffer(part_n[g], count * n, (std::string(names[g]) + " (floats)").c_str());
  }
  if (groups.size() > 3) dn::fail(DN_EINTERNAL, "the agent's model has more feature groups than x, y, z");
  check_buffer(images_size, count * frame, "images (bytes)");
  std::vector<float> rows(count * F);
  size_t offset = 0;
  for (size_t g = 0; g < groups.size(); ++g) {
    const size_t n = static_cast<size_t>(groups[g].size);
    for (size_t r = 0; r < count; ++r) std::copy_n(parts[g] + r * n, n, rows.begin() + r * F + offset);
    offset += n;
  }
  return rows;
}

}  // namespace

extern "C" {

DN_API dn_status dn_encode_params_init_size(dn_encode_params* p, uint32_t struct_size) {
  return dn::capi::init_size(__func__, p, struct_size, dn_encode_params{sizeof(dn_encode_params), 0, 0});
}

DN_API dn_status dn_agent_encode_sequence(const dn_agent* agent, const uint8_t* obs, size_t obs_size, const float* actions,
                                          size_t action_count, size_t steps, const dn_encode_params* params, float* x,
                                          size_t x_n, float* y, size_t y_n, float* z, size_t z_n) {
  return guard(__func__, [&] {
    require(agent, "agent");
    require(obs, "obs");
    require(actions, "actions");
    require(x, "x");
    dn_encode_params p;
    dn_encode_params_init(&p);
    if (params) {
      p = dn::capi::read_struct(params, p);
    }
    if (steps == 0) dn::fail(DN_EINVAL, "steps is 0");
    const auto& a = *agent->impl;
    if (a.nets->acts_on_state()) dn::fail(DN_EINVAL, "this agent acts on the env's state (model.kind = state): nothing to encode");
    const size_t frame = static_cast<size_t>(a.env_info.obs_height) * a.env_info.obs_width * a.env_info.obs_channels;
    const size_t A = static_cast<size_t>(a.env_info.action_dim);
    check_buffer(obs_size, steps * frame, "obs (bytes)");
    if (action_count != steps * A)
      dn::fail(DN_EINVAL, "action_count is " + std::to_string(action_count) + ", steps * action_dim is " +
                              std::to_string(steps * A));
    // Parts x, y, z are the family's feature groups 0, 1, 2 (group 0 the signal); a pixel learner's one
    // part is its encoder's features of the frame stacks.
    const auto groups = a.nets->feature_groups();
    auto part_size = [&](size_t g) { return g < groups.size() ? static_cast<size_t>(groups[g].size) : size_t{0}; };
    check_buffer(x_n, steps * part_size(0), "x (floats)");
    if (y) check_buffer(y_n, steps * part_size(1), "y (floats)");
    if (z) check_buffer(z_n, steps * part_size(2), "z (floats)");
    if (!a.nets->model) {
      const std::vector<float> f = dn::agent::encode_frame_stacks(*a.nets->policy, obs, static_cast<int64_t>(steps), a.nets->frames(),
                                                                  a.env_info.obs_height, a.env_info.obs_width);
      std::copy(f.begin(), f.end(), x);
      return;
    }
    const dn::analysis::Encoding e =
        dn::analysis::encode_sequence(*a.nets->model, obs, actions, static_cast<int64_t>(steps), p.seed, p.posterior_mean != 0);
    float* outs[3] = {x, y, z};
    for (size_t g = 0; g < 3; ++g)
      if (outs[g] && part_size(g) > 0) {
        const std::vector<float> f = e.group(g);
        std::copy(f.begin(), f.end(), outs[g]);
      }
  });
}

DN_API dn_status dn_agent_decode(const dn_agent* agent, const float* x, size_t x_n, const float* y, size_t y_n,
                                 const float* z, size_t z_n, size_t count, uint8_t* images, size_t images_size) {
  return guard(__func__, [&] {
    const dn::model::WorldModelFamily& model = world_model(agent);
    const std::vector<float> rows = feature_rows(agent, model, x, x_n, y, y_n, z, z_n, count, images, images_size);
    dn::analysis::decode_features(model, rows.data(), static_cast<int64_t>(count), images);
  });
}

DN_API int32_t dn_agent_feature_group_count(const dn_agent* agent) {
  if (!agent) return 0;
  if (!agent->impl->nets->model) return agent->impl->nets->policy->observation_feature_size() > 0 ? 1 : 0;
  return static_cast<int32_t>(agent->impl->nets->model->feature_groups().size());
}

DN_API const char* dn_agent_feature_group_name(const dn_agent* agent, int32_t part) {
  if (part < 0 || part >= dn_agent_feature_group_count(agent)) return nullptr;
  if (!agent->impl->nets->model) return "encoder";  // a pixel learner's own encoder
  return agent->impl->nets->model->feature_groups()[static_cast<size_t>(part)].name.c_str();
}

DN_API int32_t dn_agent_decode_view_count(const dn_agent* agent) {
  if (!agent || !agent->impl->nets->model) return 0;
  return static_cast<int32_t>(agent->decode_views.size());
}

DN_API const char* dn_agent_decode_view_name(const dn_agent* agent, int32_t view) {
  if (view < 0 || view >= dn_agent_decode_view_count(agent)) return nullptr;
  return agent->decode_views[static_cast<size_t>(view)].name.c_str();
}

DN_API const char* dn_agent_decode_view_label(const dn_agent* agent, int32_t view) {
  if (view < 0 || view >= dn_agent_decode_view_count(agent)) return nullptr;
  return agent->decode_views[static_cast<size_t>(view)].label.c_str();
}

DN_API dn_status dn_agent_decode_view(const dn_agent* agent, int32_t view, const float* x, size_t x_n, const float* y,
                                      size_t y_n, const float* z, size_t z_n, size_t steps, uint8_t* images,
                                      size_t images_size) {
  return guard(__func__, [&] {
    const dn::model::WorldModelFamily& model = world_model(agent);
    if (view < 0 || view >= dn_agent_decode_view_count(agent))
      dn::fail(DN_EINVAL, "view " + std::to_string(view) + " is not one of the agent's " +
                              std::to_string(dn_agent_decode_view_count(agent)) + " decode views");
    const std::vector<float> rows = feature_rows(agent, model, x, x_n, y, y_n, z, z_n, steps, images, images_size);
    model.decode_view(static_cast<size_t>(view), rows.data(), static_cast<int64_t>(steps), images);
  });
}

DN_API dn_status dn_probe_params_init_size(dn_probe_params* p, uint32_t struct_size) {
  return dn::capi::init_size(__func__, p, struct_size, dn_probe_params{sizeof(dn_probe_params), nullptr, nullptr, 0});
}

DN_API dn_status dn_probe_ridge(const float* features, size_t rows, size_t feature_dim, const double* targets,
                                size_t target_dim, const dn_probe_params* params, dn_probe_result* out, double* r2,
                                size_t r2_n) {
  return guard(__func__, [&] {
    require(features, "features");
    require(targets, "targets");
    require(out, "out");
    dn::capi::struct_bytes<dn_probe_result>(out->struct_size);
    dn_probe_params p;
    dn_probe_params_init(&p);
    if (params) {
      p = dn::capi::read_struct(params, p);
    }
    if (r2) check_buffer(r2_n, target_dim, "r2 (doubles)");
    // Sizes no buffer can have (their byte counts overflow): an error, before any allocation sized by them.
    constexpr size_t kMaxBytes = static_cast<size_t>(PTRDIFF_MAX);
    if (feature_dim && rows > kMaxBytes / sizeof(float) / feature_dim)
      dn::fail(DN_EINVAL, "rows x feature_dim (" + std::to_string(rows) + " x " + std::to_string(feature_dim) +
                              " floats) exceeds the address space");
    if (target_dim && rows > kMaxBytes / sizeof(double) / target_dim)
      dn::fail(DN_EINVAL, "rows x target_dim (" + std::to_string(rows) + " x " + std::to_string(target_dim) +
                              " doubles) exceeds the address space");
    if (p.lambda_count && !p.lambdas) dn::fail(DN_EINVAL, "lambdas is NULL with lambda_count > 0");
    const dn::analysis::ProbeResult r = dn::analysis::ridge_probe(
        features, static_cast<int64_t>(rows), static_cast<int64_t>(feature_dim), targets, static_cast<int64_t>(target_dim),
        p.split ? std::span<const int32_t>(p.split, rows) : std::span<const int32_t>{},
        std::span<const double>(p.lambdas, p.lambdas ? p.lambda_count : 0));
    dn::capi::write_struct(out, dn_probe_result{sizeof(dn_probe_result), r.r2_mean, r.lambda, r.train_rows,
                                                r.val_rows, r.test_rows, static_cast<int32_t>(r.dims_used)});
    if (r2) std::copy(r.r2.begin(), r.r2.end(), r2);
  });
}

DN_API dn_status dn_plot_params_init_size(dn_plot_params* p, uint32_t struct_size) {
  return dn::capi::init_size(__func__, p, struct_size, dn_plot_params{sizeof(dn_plot_params), 1200, 800, nullptr});
}

DN_API dn_status dn_plot_runs(const char* const* run_dirs, size_t run_count, const char* out_png,
                              const dn_plot_params* params) {
  return guard(__func__, [&] {
    require(run_dirs, "run_dirs");
    require(out_png, "out_png");
    if (run_count == 0) dn::fail(DN_EINVAL, "run_count is 0");
    dn_plot_params p;
    dn_plot_params_init(&p);
    if (params) {
      p = dn::capi::read_struct(params, p);
    }
    std::vector<dn::analysis::RunCurves> runs;
    for (size_t i = 0; i < run_count; ++i) {
      require(run_dirs[i], "run_dirs[i]");
      const char* label = p.labels && p.labels[i] ? p.labels[i] : run_dirs[i];
      runs.push_back(dn::analysis::read_run_curves(run_dirs[i], label));
    }
    dn::analysis::write_plot(runs, out_png, p.width, p.height);
  });
}

DN_API dn_status dn_plot_curves(const dn_plot_curve* curves, size_t curve_count, const char* title, const char* x_label,
                                int32_t log_y, const char* out_png, const dn_plot_params* params) {
  return guard(__func__, [&] {
    require(curves, "curves");
    require(out_png, "out_png");
    if (curve_count == 0) dn::fail(DN_EINVAL, "curve_count is 0");
    int width = 900, height = 600;
    if (params) {
      dn_plot_params p;
      dn_plot_params_init(&p);
      p = dn::capi::read_struct(params, p);
      width = p.width;
      height = p.height;
    }
    std::vector<dn::analysis::Curve> list;
    // The array's stride is the caller's struct size (an older or newer caller's elements are not ours).
    const uint32_t stride = curves[0].struct_size;
    const auto* bytes = reinterpret_cast<const unsigned char*>(curves);
    const dn_plot_curve defaults{sizeof(dn_plot_curve), nullptr, nullptr, nullptr, 0};
    for (size_t i = 0; i < curve_count; ++i) {
      const auto* element = reinterpret_cast<const dn_plot_curve*>(bytes + i * stride);
      if (element->struct_size != stride)
        dn::fail(DN_EINVAL, "curves[" + std::to_string(i) + "].struct_size is " + std::to_string(element->struct_size) +
                                ", curves[0]'s is " + std::to_string(stride) + ": the elements of one array share a size");
      const dn_plot_curve c = dn::capi::read_struct(element, defaults);
      if (c.count > 0 && (!c.x || !c.y))
        dn::fail(DN_EINVAL, "curves[" + std::to_string(i) + "] has " + std::to_string(c.count) + " points and NULL x or y");
      dn::analysis::Curve curve;
      curve.label = c.label ? c.label : "";
      if (c.count) curve.x.assign(c.x, c.x + c.count), curve.y.assign(c.y, c.y + c.count);
      list.push_back(std::move(curve));
    }
    dn::analysis::write_curves_plot(list, title ? title : "", x_label ? x_label : "", log_y != 0, out_png, width, height);
  });
}

}  // extern "C"
