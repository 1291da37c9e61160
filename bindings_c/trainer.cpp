// C handles over dn::train::Trainer.
#include "denoise/trainer.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <memory>

#include "bindings_c/guard.h"
#include "bindings_c/struct_abi.h"
#include "bindings_c/metrics.h"
#include "train/trainer.h"

struct dn_trainer {
  std::unique_ptr<dn::train::Trainer> impl;
  dn_metrics last;
};

using dn::capi::guard;
using dn::capi::require;

namespace {
// A failed trainer call of a multi-process run may leave the other ranks in a collective: this process
// then skips MPI's orderly shutdown at exit, so the launcher ends the job (dist::abandon_collectives).
template <typename Body>
auto collective(Body&& body) {
  try {
    return body();
  } catch (...) {
    dn::dist::abandon_collectives();
    throw;
  }
}
}  // namespace

extern "C" {

DN_API size_t dn_metrics_count(const dn_metrics* m) { return m ? m->entries.size() : 0; }

DN_API const char* dn_metrics_name(const dn_metrics* m, size_t i) {
  return m && i < m->entries.size() ? m->entries[i].first.c_str() : nullptr;
}

DN_API double dn_metrics_value(const dn_metrics* m, size_t i) {
  return m && i < m->entries.size() ? m->entries[i].second : std::numeric_limits<double>::quiet_NaN();
}

DN_API double dn_metrics_find(const dn_metrics* m, const char* name, double fallback) {
  if (!m || !name) return fallback;
  for (const auto& [n, v] : m->entries)
    if (n == name) return v;
  return fallback;
}

DN_API dn_status dn_trainer_params_init_size(dn_trainer_params* p, uint32_t struct_size) {
  return dn::capi::init_size(
      __func__, p, struct_size,
      dn_trainer_params{sizeof(dn_trainer_params), "quick", nullptr, nullptr, nullptr, 0, nullptr, -1, nullptr, 1, nullptr});
}

DN_API dn_status dn_trainer_create(dn_trainer** out, const dn_trainer_params* params) {
  return guard(__func__, [&] {
    require(out, "out");
    *out = nullptr;
    dn_trainer_params p;
    dn_trainer_params_init(&p);
    if (params) {
      p = dn::capi::read_struct(params, p);
    }
    if (p.settings_count > 0) require(p.settings, "settings");
    if (p.threads < 1) dn::fail(DN_EINVAL, "dn_trainer_params.threads must be >= 1");
    dn::train::Config config = dn::train::Config::preset(p.preset ? p.preset : "quick");
    if (p.model) config.apply_model_variant(p.model, p.preset ? p.preset : "quick");
    if (p.config_file) config.merge_toml_file(p.config_file);
    for (size_t i = 0; i < p.settings_count; ++i) {
      require(p.settings[i], "settings[i]");
      config.set(p.settings[i]);
    }
    if (p.env_id) config.set("env.id", p.env_id);
    if (p.seed >= 0) config.set("train.seed", std::to_string(p.seed));
    auto t = std::make_unique<dn_trainer>();
    const dn::dist::Launch launch = dn::dist::parse_launch(p.distributed);
    t->impl = collective([&] { return std::make_unique<dn::train::Trainer>(config, p.run_dir ? p.run_dir : "", p.threads, launch); });
    *out = t.release();
  });
}

DN_API void dn_trainer_destroy(dn_trainer* t) {
  guard(__func__, [&] { delete t; });
}

DN_API dn_status dn_trainer_run(dn_trainer* t, int64_t total_env_steps, dn_progress_fn progress, void* user_data) {
  return guard(__func__, [&]() -> dn_status {
    require(t, "trainer");
    const bool finished = collective([&] {
      return t->impl->run(total_env_steps, [&](const dn::train::Metrics& m) {
        t->last.entries = m;
        return !progress || progress(&t->last, user_data) == 0;
      });
    });
    t->last.entries = t->impl->last_metrics();
    if (!finished) {
      dn::capi::set_last_error("dn_trainer_run: stopped by the progress callback at " +
                               std::to_string(t->impl->env_steps()) + " env steps");
      return DN_EABORTED;
    }
    return DN_OK;
  });
}

DN_API dn_status dn_trainer_evaluate(dn_trainer* t, int32_t episodes, uint64_t seed, double* returns, size_t n) {
  return guard(__func__, [&] {
    require(t, "trainer");
    require(returns, "returns");
    if (episodes < 1) dn::fail(DN_EINVAL, "episodes must be >= 1");
    if (n < static_cast<size_t>(episodes))
      dn::fail(DN_EBUFSIZE, "returns holds " + std::to_string(n) + " values, " + std::to_string(episodes) + " needed");
    const auto r = collective([&] { return t->impl->evaluate(episodes, seed, t->impl->test_mode()); });
    std::copy(r.returns.begin(), r.returns.end(), returns);
  });
}

DN_API dn_status dn_trainer_save(dn_trainer* t) {
  return guard(__func__, [&] {
    require(t, "trainer");
    collective([&] { t->impl->save_checkpoint(); });
  });
}

DN_API int64_t dn_trainer_env_steps(const dn_trainer* t) { return t ? t->impl->env_steps() : 0; }
DN_API int32_t dn_trainer_resumed(const dn_trainer* t) { return t && t->impl->resumed() ? 1 : 0; }
DN_API int32_t dn_trainer_rank(const dn_trainer* t) { return t ? t->impl->rank() : 0; }
DN_API int32_t dn_trainer_processes(const dn_trainer* t) { return t ? t->impl->processes() : 0; }

DN_API const dn_metrics* dn_trainer_last_metrics(const dn_trainer* t) { return t ? &t->last : nullptr; }

DN_API dn_status dn_trainer_config_toml(const dn_trainer* t, char* buffer, size_t size, size_t* needed) {
  return guard(__func__, [&] {
    require(t, "trainer");
    const std::string text = t->impl->config().to_toml();
    if (needed) *needed = text.size() + 1;
    if (!buffer || size < text.size() + 1)
      dn::fail(DN_EBUFSIZE, "config text needs " + std::to_string(text.size() + 1) + " bytes");
    std::memcpy(buffer, text.c_str(), text.size() + 1);
  });
}

}  // extern "C"
