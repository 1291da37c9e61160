// C glue of denoise/regress.h: the joint-position regression experiment.
#include "denoise/regress.h"

#include <algorithm>
#include <string>

#include "bindings_c/guard.h"
#include "bindings_c/struct_abi.h"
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
  return o;
}

size_t curve_points(const dn_regress_params& p) {
  if (p.eval_every < 1) dn::fail(DN_EINVAL, "dn_regress_params.eval_every must be >= 1");
  if (p.steps < 0) dn::fail(DN_EINVAL, "dn_regress_params.steps must be >= 0");
  return dn::analysis::regression_eval_steps(p.steps, p.eval_every).size();
}

}  // namespace

extern "C" {

namespace {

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

}  // extern "C"
