// C functions over the engine and training benchmarks (lib/nn/bench.h, lib/bench/train_bench.h).
#include "denoise/bench.h"

#include <cstddef>
#include <cstring>
#include <string>

#include "bench/train_bench.h"
#include "bindings_c/guard.h"
#include "bindings_c/struct_abi.h"
#include "nn/bench.h"

using dn::capi::guard;
using dn::capi::require;

extern "C" {

DN_API dn_status dn_bench_nn_params_init_size(dn_bench_nn_params* params, uint32_t struct_size) {
  return dn::capi::init_size(__func__, params, struct_size,
                             dn_bench_nn_params{sizeof(dn_bench_nn_params), 2, 5, DN_BENCH_NN_ALL, nullptr, 0, 50, 50});
}

DN_API dn_status dn_bench_nn_run(const dn_bench_nn_params* params, dn_bench_row_fn on_row, void* user_data) {
  return guard(__func__, [&]() -> dn_status {
    require(reinterpret_cast<const void*>(on_row), "on_row");
    dn_bench_nn_params p;
    dn_bench_nn_params_init(&p);
    if (params) {
      p = dn::capi::read_struct(params, p);
    }
    if (p.threads < 1 || p.repeats < 1) dn::fail(DN_EINVAL, "dn_bench_nn_params: threads and repeats must be >= 1");
    if (p.sequence_batch < 1 || p.sequence_length < 1)
      dn::fail(DN_EINVAL, "dn_bench_nn_params: sequence_batch and sequence_length must be >= 1");
    if (p.frames_count > 0) require(p.frames, "dn_bench_nn_params.frames");
    dn::nn::BenchOptions o;
    o.threads = p.threads;
    o.repeats = p.repeats;
    o.encoder_decoder = (p.rows & DN_BENCH_NN_ENCODER_DECODER) != 0;
    o.gru_mlp = (p.rows & DN_BENCH_NN_GRU_MLP) != 0;
    o.matmul = (p.rows & DN_BENCH_NN_MATMUL) != 0;
    if (p.frames) {
      o.encoder_decoder_frames.assign(p.frames, p.frames + p.frames_count);
      for (int64_t f : o.encoder_decoder_frames)
        if (f < 1) dn::fail(DN_EINVAL, "dn_bench_nn_params.frames: frame counts must be >= 1");
    }
    o.sequence_batch = p.sequence_batch;
    o.sequence_length = p.sequence_length;
    const std::string cpu = dn::nn::cpu_model();
    const bool completed = dn::nn::run_nn_benchmarks(o, [&](const dn::nn::BenchRow& r) {
      const dn_bench_row row{sizeof(dn_bench_row), r.name.c_str(), r.frames, r.threads, 0, 0, r.repeats,
                             r.ms, r.ms_min, r.gflops, dn::bench::peak_rss_mb(), r.flops, r.peak_gflops,
                             r.peak_gflops > 0 ? r.gflops / r.peak_gflops : 0.0, cpu.c_str()};
      return on_row(&row, user_data) == 0;
    });
    if (!completed) dn::fail(DN_EABORTED, "stopped by the row callback");
    return DN_OK;
  });
}

DN_API dn_status dn_bench_train_params_init_size(dn_bench_train_params* params, uint32_t struct_size) {
  return dn::capi::init_size(__func__, params, struct_size,
                             dn_bench_train_params{sizeof(dn_bench_train_params), nullptr, nullptr, 0, 0, 6, 2, 3,
                                                   DN_BENCH_TRAIN_ALL, 0, 1, nullptr, 0, 17});
}

namespace {

// The options of dn_bench_train_params, checked.
dn::bench::TrainBenchOptions train_options(const dn_bench_train_params* params) {
  dn_bench_train_params p;
  dn_bench_train_params_init(&p);
  if (params) p = dn::capi::read_struct(params, p);  // 0.1-0.3's struct ends before state_dim: its default
  dn::bench::TrainBenchOptions o;
  if (p.preset) o.preset = p.preset;
  if (p.model) o.model = p.model;
  o.batch = p.batch;
  o.chunk = p.chunk;
  o.action_dim = p.action_dim;
  o.threads = p.threads;
  o.repeats = p.repeats;
  o.model_update = (p.rows & DN_BENCH_TRAIN_MODEL) != 0;
  o.policy_update = (p.rows & DN_BENCH_TRAIN_POLICY) != 0;
  o.latent_sac_update = (p.rows & DN_BENCH_TRAIN_LATENT_SAC) != 0;
  o.state_sac_update = (p.rows & DN_BENCH_TRAIN_STATE_SAC) != 0;
  o.curl_update = (p.rows & DN_BENCH_TRAIN_CURL) != 0;
  o.dbc_update = (p.rows & DN_BENCH_TRAIN_DBC) != 0;
  o.pisac_update = (p.rows & DN_BENCH_TRAIN_PISAC) != 0;
  o.state_dim = p.state_dim;
  o.seed = p.seed;
  o.release_grads = p.release_grads != 0;
  if (p.settings_count > 0) require(p.settings, "dn_bench_train_params.settings");
  for (size_t i = 0; i < p.settings_count; ++i) {
    require(p.settings[i], "dn_bench_train_params.settings[i]");
    o.settings.emplace_back(p.settings[i]);
  }
  return o;
}

}  // namespace

DN_API dn_status dn_bench_train_write_case(const dn_bench_train_params* params, const char* path) {
  return guard(__func__, [&]() -> dn_status {
    require(path, "path");
    dn::bench::write_torch_case(train_options(params), path);
    return DN_OK;
  });
}

DN_API dn_status dn_bench_train_run(const dn_bench_train_params* params, dn_bench_row_fn on_row, void* user_data) {
  return guard(__func__, [&]() -> dn_status {
    require(reinterpret_cast<const void*>(on_row), "on_row");
    const dn::bench::TrainBenchOptions o = train_options(params);
    const std::string cpu = dn::nn::cpu_model();
    const bool completed = dn::bench::run_train_benchmarks(o, [&](const dn::bench::TrainBenchRow& r) {
      const double gflops = r.flops / r.ms * 1e-6;
      const dn_bench_row row{sizeof(dn_bench_row),
                             r.name.c_str(),
                             r.batch * r.chunk,
                             r.threads,
                             static_cast<int32_t>(r.batch),
                             static_cast<int32_t>(r.chunk),
                             r.repeats,
                             r.ms,
                             r.ms_min,
                             gflops,
                             r.peak_rss_mb,
                             r.flops,
                             r.peak_gflops,
                             r.peak_gflops > 0 ? gflops / r.peak_gflops : 0.0,
                             cpu.c_str()};
      return on_row(&row, user_data) == 0;
    });
    if (!completed) dn::fail(DN_EABORTED, "stopped by the row callback");
    return DN_OK;
  });
}

}  // extern "C"
