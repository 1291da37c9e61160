// C glue of denoise/regress.h: the joint-position regression experiment.
#include "denoise/regress.h"

#include <algorithm>
#include <string>

#include "bindings_c/guard.h"
#include "bindings_c/struct_abi.h"
#include "regress/align_uniform.h"
#include "regress/regress.h"

using dn::capi::check_buffer;
using dn::capi::guard;
using dn::capi::require;

namespace {

dn_regress_params read_params(const dn_regress_params* params) {
  dn_regress_params p;
  dn_regress_params_init(&p);
  if (params) {
    p = dn::capi::read_struct(params, p);
  }
  return p;
}

dn::analysis::RegressOptions to_options(const dn_regress_params& p) {
  dn::analysis::RegressOptions o;
  o.env_id = p.env_id ? p.env_id : dn::analysis::kRegressDefaultEnv;
  o.encoder_run = p.encoder_run ? p.encoder_run : "";
  o.scratch = p.scratch != 0;
  o.preset = p.preset ? p.preset : "paper";
  o.train_size = p.train_size;
  o.test_size = p.test_size;
  o.label_dims = p.label_dims;
  o.label_offset = p.label_offset;
  o.steps = p.steps;
  o.eval_every = p.eval_every;
  o.batch = p.batch;
  o.hidden = p.hidden;
  o.lr = p.lr;
  o.weight_decay = p.weight_decay;
  o.frame_stride = p.frame_stride;
  o.use_agent_policy = p.use_agent_policy != 0;
  o.seed = p.seed;
  o.threads = p.threads;
  o.frames = p.frames;
  return o;
}

size_t curve_points(const dn_regress_params& p) {
  if (p.eval_every < 1) dn::fail(DN_EINVAL, "dn_regress_params.eval_every must be >= 1");
  if (p.steps < 0) dn::fail(DN_EINVAL, "dn_regress_params.steps must be >= 0");
  return dn::analysis::regression_eval_steps(p.steps, p.eval_every).size();
}

dn_pretrain_params read_pretrain_params(const dn_pretrain_params* params) {
  dn_pretrain_params p;
  dn_pretrain_params_init(&p);
  if (params) p = dn::capi::read_struct(params, p);
  return p;
}

dn::analysis::PretrainOptions to_options(const dn_pretrain_params& p) {
  dn::analysis::PretrainOptions o;
  o.method = p.method ? p.method : "align_uniform";
  o.env_id = p.env_id ? p.env_id : dn::analysis::kRegressDefaultEnv;
  o.out_dir = p.out_dir ? p.out_dir : "";
  o.preset = p.preset ? p.preset : "paper";
  o.samples = p.samples;
  o.frame_stride = p.frame_stride;
  o.batch = p.batch;
  o.steps = p.steps;
  o.lr = p.lr;
  o.momentum = p.momentum;
  o.weight_decay = p.weight_decay;
  o.log_every = p.log_every;
  o.seed = p.seed;
  o.threads = p.threads;
  return o;
}

size_t pretrain_points(const dn_pretrain_params& p) {
  if (p.steps < 1) dn::fail(DN_EINVAL, "dn_pretrain_params.steps must be >= 1");
  if (p.log_every < 1) dn::fail(DN_EINVAL, "dn_pretrain_params.log_every must be >= 1");
  return dn::analysis::pretrain_log_steps(p.steps, p.log_every).size();
}

}  // namespace

extern "C" {

namespace {

dn_pretrain_params pretrain_defaults() {
  dn_pretrain_params d{};
  d.struct_size = sizeof(dn_pretrain_params);
  const dn::analysis::PretrainOptions o;
  d.method = nullptr;
  d.env_id = nullptr;
  d.out_dir = nullptr;
  d.preset = nullptr;
  d.samples = o.samples;
  d.frame_stride = o.frame_stride;
  d.batch = o.batch;
  d.steps = o.steps;
  d.lr = o.lr;
  d.momentum = o.momentum;
  d.weight_decay = o.weight_decay;
  d.log_every = o.log_every;
  d.seed = o.seed;
  d.threads = o.threads;
  return d;
}

dn_regress_params regress_defaults() {
  dn_regress_params d{};
  dn_regress_params* p = &d;
  p->struct_size = sizeof(dn_regress_params);
  p->env_id = nullptr;
  p->encoder_run = nullptr;
  p->scratch = 0;
  p->preset = nullptr;
  p->train_size = 5000;
  p->test_size = 1000;
  p->label_dims = 9;
  p->label_offset = 0;
  p->steps = 5000;
  p->eval_every = 250;
  p->batch = 32;
  p->hidden = 256;
  p->lr = 8e-5;
  p->weight_decay = -1.0;
  p->frame_stride = 5;
  p->use_agent_policy = 1;
  p->seed = 0;
  p->threads = 1;
  p->frames = 1;
  return d;
}

}  // namespace

DN_API dn_status dn_regress_params_init_size(dn_regress_params* p, uint32_t struct_size) {
  return dn::capi::init_size(__func__, p, struct_size, regress_defaults());
}

DN_API dn_status dn_regress_curve_points(const dn_regress_params* params, size_t* points) {
  return guard(__func__, [&] {
    require(params, "params");
    require(points, "points");
    *points = curve_points(read_params(params));
  });
}

DN_API dn_status dn_regress_run(const dn_regress_params* params, dn_regress_progress_fn progress, void* user_data,
                                dn_regress_result* out, int64_t* steps, double* test_mse, double* train_mse,
                                size_t curve_n, double* test_mse_per_dim, size_t per_dim_n) {
  return guard(__func__, [&] {
    require(out, "out");
    dn::capi::struct_bytes<dn_regress_result>(out->struct_size);
    const dn_regress_params p = read_params(params);
    const size_t points = curve_points(p);
    if (steps) check_buffer(curve_n, points, "steps (entries)");
    if (test_mse) check_buffer(curve_n, points, "test_mse (entries)");
    if (train_mse) check_buffer(curve_n, points, "train_mse (entries)");
    if (test_mse_per_dim) check_buffer(per_dim_n, static_cast<size_t>(std::max(p.label_dims, 0)), "test_mse_per_dim (entries)");
    dn::analysis::RegressProgressFn fn;
    if (progress)
      fn = [&](const dn::analysis::RegressProgress& q) {
        const dn_regress_progress c{sizeof(dn_regress_progress), q.phase, q.set, q.frames, q.frames_total,
                                    q.step, q.steps_total, q.train_mse, q.test_mse};
        return progress(&c, user_data) == 0;
      };
    const dn::analysis::RegressResult r = dn::analysis::run_regression(to_options(p), fn);
    dn_regress_result res{};
    res.struct_size = sizeof(dn_regress_result);
    res.points = r.curve.size();
    res.final_train_mse = r.final_train_mse;
    res.final_test_mse = r.final_test_mse;
    res.baseline_test_mse = r.baseline_test_mse;
    res.train_rows = r.train_rows;
    res.test_rows = r.test_rows;
    res.label_dims = r.label_dims;
    res.policies = r.policies;
    res.fine_tuned = r.fine_tuned ? 1 : 0;
    res.image_size = r.image_size;
    res.weight_decay = r.weight_decay;
    res.encoder_parameters = r.encoder_parameters;
    res.head_parameters = r.head_parameters;
    res.embedding_size = r.embedding_size;
    res.collect_seconds = r.collect_seconds;
    res.train_seconds = r.train_seconds;
    for (size_t i = 0; i < r.curve.size(); ++i) {
      if (steps) steps[i] = r.curve[i].step;
      if (test_mse) test_mse[i] = r.curve[i].test_mse;
      if (train_mse) train_mse[i] = r.curve[i].train_mse;
    }
    if (test_mse_per_dim) std::copy(r.final_test_mse_per_dim.begin(), r.final_test_mse_per_dim.end(), test_mse_per_dim);
    dn::capi::write_struct(out, res);
  });
}

DN_API dn_status dn_pretrain_params_init_size(dn_pretrain_params* p, uint32_t struct_size) {
  return dn::capi::init_size(__func__, p, struct_size, pretrain_defaults());
}

DN_API dn_status dn_pretrain_curve_points(const dn_pretrain_params* params, size_t* points) {
  return guard(__func__, [&] {
    require(params, "params");
    require(points, "points");
    *points = pretrain_points(read_pretrain_params(params));
  });
}

DN_API dn_status dn_pretrain_run(const dn_pretrain_params* params, dn_pretrain_progress_fn progress, void* user_data,
                                 dn_pretrain_result* out, int64_t* steps, double* loss, double* align,
                                 double* uniform, size_t curve_n) {
  return guard(__func__, [&] {
    require(params, "params");
    if (out) dn::capi::struct_bytes<dn_pretrain_result>(out->struct_size);
    const dn_pretrain_params p = read_pretrain_params(params);
    const size_t points = pretrain_points(p);
    if (steps) check_buffer(curve_n, points, "steps (entries)");
    if (loss) check_buffer(curve_n, points, "loss (entries)");
    if (align) check_buffer(curve_n, points, "align (entries)");
    if (uniform) check_buffer(curve_n, points, "uniform (entries)");
    dn::analysis::PretrainProgressFn fn;
    if (progress)
      fn = [&](const dn::analysis::PretrainProgress& q) {
        const dn_pretrain_progress c{sizeof(dn_pretrain_progress), q.phase, q.frames, q.frames_total, q.step,
                                     q.steps_total, q.loss, q.align, q.uniform, q.lr};
        return progress(&c, user_data) == 0;
      };
    const dn::analysis::PretrainResult r = dn::analysis::run_pretrain(to_options(p), fn);
    for (size_t i = 0; i < r.curve.size(); ++i) {
      if (steps) steps[i] = r.curve[i].step;
      if (loss) loss[i] = r.curve[i].loss;
      if (align) align[i] = r.curve[i].align;
      if (uniform) uniform[i] = r.curve[i].uniform;
    }
    if (!out) return;
    dn_pretrain_result res{};
    res.struct_size = sizeof(dn_pretrain_result);
    res.image_size = r.image_size;
    res.frames = r.frames;
    res.steps = r.steps;
    res.cnn_depth = r.architecture.cnn_depth;
    res.embedding_size = r.architecture.embedding_size;
    res.encoder_parameters = r.encoder_parameters;
    res.projection_parameters = r.projection_parameters;
    res.lr = r.lr;
    if (!r.curve.empty()) {
      res.final_loss = r.curve.back().loss;
      res.final_align = r.curve.back().align;
      res.final_uniform = r.curve.back().uniform;
    }
    res.collect_seconds = r.collect_seconds;
    res.train_seconds = r.train_seconds;
    dn::capi::write_struct(out, res);
  });
}

}  // extern "C"
