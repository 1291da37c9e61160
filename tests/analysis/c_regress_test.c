/* denoise/regress.h from C99: defaults, the curve length, a tiny from-scratch run on reacher_easy (its two
 * joint angles as labels, the debug preset's encoder), the error paths, stopping from the callback,
 * dn_plot_curves, and dn_pretrain_run: a tiny contrastive encoder run that dn_regress_run fine-tunes. */
#define _XOPEN_SOURCE 700 /* mkdtemp */
#include <denoise/denoise.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "../api/expect.h"

static int32_t count_points(const dn_regress_progress* p, void* user) {
  if (p->struct_size == sizeof(dn_regress_progress) && p->phase == DN_REGRESS_TRAIN) ++*(int*)user;
  return 0;
}

static int32_t stop_at_training(const dn_regress_progress* p, void* user) {
  (void)user;
  return p->phase == DN_REGRESS_TRAIN;
}

static int32_t stop_pretrain(const dn_pretrain_progress* p, void* user) {
  (void)user;
  return p->struct_size == sizeof(dn_pretrain_progress) && p->phase == DN_PRETRAIN_TRAIN;
}

static int file_exists(const char* dir, const char* name) {
  char path[300];
  FILE* f;
  snprintf(path, sizeof path, "%s/%s", dir, name);
  f = fopen(path, "rb");
  if (f) fclose(f);
  return f != NULL;
}

static void remove_run(const char* run) {
  char path[300];
  snprintf(path, sizeof path, "%s/encoder.safetensors", run);
  remove(path);
  snprintf(path, sizeof path, "%s/pretrain.json", run);
  remove(path);
  remove(run);
}

static void pretrain(const char* dir) {
  char run[256], stopped[256];
  dn_pretrain_params p;
  dn_pretrain_result r = DN_PRETRAIN_RESULT_INIT;
  dn_regress_params rp;
  dn_regress_result rr = DN_REGRESS_RESULT_INIT;
  size_t points = 0;
  int64_t steps[4];
  double loss[4], align[4], uniform[4];
  int i;

  dn_pretrain_params_init(&p);
  EXPECT(p.struct_size == sizeof p && p.method == NULL && p.env_id == NULL && p.out_dir == NULL && p.preset == NULL);
  EXPECT(p.samples == 10000 && p.frame_stride == 5 && p.batch == 128 && p.steps == 1000 && p.lr < 0);
  EXPECT(p.momentum == 0.9 && p.weight_decay == 1e-4 && p.log_every == 50 && p.threads == 1);
  EXPECT(dn_pretrain_curve_points(&p, &points) == DN_OK && points == 20);
  EXPECT(dn_pretrain_params_init_size(&p, 12) == DN_EVERSION && contains(dn_last_error(), "struct_size"));
  dn_pretrain_params_init(&p);

  snprintf(run, sizeof run, "%s/encoder", dir);
  p.env_id = "reacher_easy";
  p.preset = "debug";
  p.samples = 64;
  p.batch = 16;
  p.steps = 30;
  p.log_every = 10;
  p.seed = 3;
  EXPECT(dn_pretrain_run(&p, NULL, NULL, &r, NULL, NULL, NULL, NULL, 0) == DN_EINVAL); /* no out_dir */
  EXPECT(contains(dn_last_error(), "out_dir"));
  p.out_dir = run;
  EXPECT(dn_pretrain_run(&p, NULL, NULL, &r, steps, NULL, NULL, NULL, 2) == DN_EBUFSIZE);
  EXPECT(!file_exists(run, "encoder.safetensors"));
  EXPECT(dn_pretrain_run(&p, NULL, NULL, &r, steps, loss, align, uniform, 4) == DN_OK);
  EXPECT(steps[0] == 10 && steps[2] == 30);
  for (i = 0; i < 3; ++i) EXPECT(isfinite(loss[i]) && fabs(loss[i] - align[i] - uniform[i]) < 1e-9);
  EXPECT(r.frames == 64 && r.steps == 30 && r.image_size == 64 && r.embedding_size == 32);
  EXPECT(r.final_loss == loss[2] && fabs(r.lr - 0.12 * 16 / 256) < 1e-12);
  EXPECT(r.encoder_parameters > 0 && r.projection_parameters > 0);
  EXPECT(file_exists(run, "encoder.safetensors") && file_exists(run, "pretrain.json"));
  /* a finished run is never overwritten */
  EXPECT(dn_pretrain_run(&p, NULL, NULL, &r, NULL, NULL, NULL, NULL, 0) == DN_EINVAL);
  EXPECT(contains(dn_last_error(), "already holds an encoder run"));
  /* stopped from the callback: no encoder run written */
  snprintf(stopped, sizeof stopped, "%s/stopped", dir);
  p.out_dir = stopped;
  EXPECT(dn_pretrain_run(&p, stop_pretrain, NULL, NULL, NULL, NULL, NULL, NULL, 0) == DN_EABORTED);
  EXPECT(!file_exists(stopped, "encoder.safetensors"));
  remove(stopped);
  p.method = "simclr";
  EXPECT(dn_pretrain_run(&p, NULL, NULL, NULL, NULL, NULL, NULL, NULL, 0) == DN_EINVAL);
  EXPECT(contains(dn_last_error(), "unknown method 'simclr'"));
  EXPECT(dn_pretrain_run(NULL, NULL, NULL, NULL, NULL, NULL, NULL, NULL, 0) == DN_EINVAL);

  /* the regression fine-tunes the encoder run */
  dn_regress_params_init(&rp);
  rp.env_id = "reacher_easy";
  rp.encoder_run = run;
  rp.label_dims = 2;
  rp.train_size = 32;
  rp.test_size = 16;
  rp.batch = 8;
  rp.steps = 5;
  rp.eval_every = 5;
  EXPECT(dn_regress_run(&rp, NULL, NULL, &rr, NULL, NULL, NULL, 0, NULL, 0) == DN_OK);
  EXPECT(rr.fine_tuned == 1 && rr.policies == 2 && rr.embedding_size == 32 && isfinite(rr.final_test_mse));
  remove_run(run);
}

int main(void) {
  char dir[] = "/tmp/denoise_c_regress_XXXXXX";
  char path[256];
  dn_regress_params p;
  dn_regress_result r = DN_REGRESS_RESULT_INIT, r2 = DN_REGRESS_RESULT_INIT;
  size_t points = 0, i;
  int64_t steps[8];
  double test[8], train[8], test2[8], per_dim[2];
  double x[3] = {0, 10, 20}, y[3] = {1.0, 0.5, 0.25};
  dn_plot_curve curve = DN_PLOT_CURVE_INIT;
  int callbacks = 0;
  FILE* f;

  if (!mkdtemp(dir)) {
    perror("mkdtemp");
    return 1;
  }
  dn_regress_params_init(&p);
  EXPECT(p.struct_size == sizeof p && p.env_id == NULL && p.encoder_run == NULL && p.scratch == 0);
  EXPECT(p.train_size == 5000 && p.test_size == 1000 && p.label_dims == 9 && p.label_offset == 0);
  EXPECT(p.batch == 32 && p.hidden == 256);
  EXPECT(p.lr == 8e-5 && p.weight_decay < 0 && p.frame_stride == 5 && p.use_agent_policy == 1 && p.threads == 1);
  EXPECT(p.frames == 1 && p.reserved_0_9 == 0);
  EXPECT(dn_regress_curve_points(&p, &points) == DN_OK && points == 21); /* 0, 250, ..., 5000 */
  p.steps = 25;
  p.eval_every = 10;
  EXPECT(dn_regress_curve_points(&p, &points) == DN_OK && points == 4); /* 0, 10, 20, 25 */

  p.env_id = "reacher_easy";
  p.scratch = 1;
  p.preset = "debug";
  p.label_dims = 2;
  p.train_size = 64;
  p.test_size = 32;
  p.batch = 16;
  p.seed = 5;
  EXPECT(dn_regress_run(&p, count_points, &callbacks, &r, steps, test, train, 8, per_dim, 2) == DN_OK);
  EXPECT(r.points == 4 && callbacks == 4);
  EXPECT(steps[0] == 0 && steps[1] == 10 && steps[2] == 20 && steps[3] == 25);
  EXPECT(isnan(train[0]) && isfinite(train[1]) && isfinite(train[3]));
  for (i = 0; i < 4; ++i) EXPECT(isfinite(test[i]) && test[i] > 0);
  EXPECT(r.final_test_mse == test[3]);
  EXPECT(fabs((per_dim[0] + per_dim[1]) / 2 - r.final_test_mse) < 1e-9 * r.final_test_mse);
  EXPECT(r.train_rows == 64 && r.test_rows == 32 && r.label_dims == 2 && r.image_size == 64);
  EXPECT(r.policies == 2 && r.fine_tuned == 0 && r.weight_decay == 0.0);
  EXPECT(r.embedding_size == 32 && r.encoder_parameters > 0 && r.head_parameters > 0);
  EXPECT(r.baseline_test_mse > 0 && isfinite(r.final_train_mse));
  /* deterministic: the same options give the same curve */
  EXPECT(dn_regress_run(&p, NULL, NULL, &r2, NULL, test2, NULL, 4, NULL, 0) == DN_OK);
  EXPECT(memcmp(test, test2, sizeof(double) * 4) == 0 && r2.final_train_mse == r.final_train_mse);

  /* errors, each naming the problem */
  EXPECT(dn_regress_run(&p, NULL, NULL, &r, steps, NULL, NULL, 3, NULL, 0) == DN_EBUFSIZE);
  EXPECT(contains(dn_last_error(), "steps (entries) holds 3, 4 needed"));
  EXPECT(dn_regress_run(&p, NULL, NULL, &r, NULL, NULL, NULL, 0, per_dim, 1) == DN_EBUFSIZE);
  p.label_dims = 9;
  EXPECT(dn_regress_run(&p, NULL, NULL, &r, NULL, NULL, NULL, 0, NULL, 0) == DN_EINVAL);
  EXPECT(contains(dn_last_error(), "fewer than the 9 label dims"));
  p.label_dims = 2;
  p.scratch = 0; /* neither an encoder run nor scratch */
  EXPECT(dn_regress_run(&p, NULL, NULL, &r, NULL, NULL, NULL, 0, NULL, 0) == DN_EINVAL);
  EXPECT(contains(dn_last_error(), "encoder run"));
  p.scratch = 1;
  p.env_id = "no_such_env";
  EXPECT(dn_regress_run(&p, NULL, NULL, &r, NULL, NULL, NULL, 0, NULL, 0) == DN_ENOTFOUND);
  p.env_id = "reacher_easy";
  EXPECT(dn_regress_run(&p, stop_at_training, NULL, &r, NULL, NULL, NULL, 0, NULL, 0) == DN_EABORTED);
  EXPECT(dn_regress_run(&p, NULL, NULL, NULL, NULL, NULL, NULL, 0, NULL, 0) == DN_EINVAL);
  r.struct_size = 8;
  EXPECT(dn_regress_run(&p, NULL, NULL, &r, NULL, NULL, NULL, 0, NULL, 0) == DN_EVERSION);
  p.struct_size = 8;
  EXPECT(dn_regress_curve_points(&p, &points) == DN_EVERSION);
  p.struct_size = sizeof p;
  p.eval_every = 0;
  EXPECT(dn_regress_curve_points(&p, &points) == DN_EINVAL);

  /* plot */
  curve.label = "mse";
  curve.x = x;
  curve.y = y;
  curve.count = 3;
  snprintf(path, sizeof path, "%s/curves.png", dir);
  EXPECT(dn_plot_curves(&curve, 1, "title", "steps", 1, path, NULL) == DN_OK);
  f = fopen(path, "rb");
  EXPECT(f != NULL);
  if (f) fclose(f);
  remove(path);
  EXPECT(dn_plot_curves(&curve, 0, "title", "steps", 1, path, NULL) == DN_EINVAL);
  curve.y = NULL;
  EXPECT(dn_plot_curves(&curve, 1, "title", "steps", 0, path, NULL) == DN_EINVAL);
  curve.y = y;
  curve.struct_size = 4;
  EXPECT(dn_plot_curves(&curve, 1, "title", "steps", 0, path, NULL) == DN_EVERSION);
  curve.struct_size = sizeof curve;
  EXPECT(dn_plot_curves(&curve, 1, "title", "steps", 0, "/nonexistent/dir/x.png", NULL) == DN_EIO);
  pretrain(dir);
  remove(dir);

  printf("c_regress_test: %d passed, %d failed\n", passed, failed);
  return failed ? 1 : 0;
}
