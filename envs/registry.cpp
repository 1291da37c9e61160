#include "envs/registry.h"

#include <functional>

#include "core/error.h"
#include "envs/reacher/reacher.h"

namespace dn::envs {
namespace {

struct Entry {
  RegisteredEnv info;
  std::function<std::unique_ptr<Task>()> make_task;
  EnvConfig config;
};

const std::vector<Entry>& entries() {
  static const std::vector<Entry> table = [] {
    std::vector<Entry> t;
    auto reacher = [] { return std::make_unique<ReacherEasy>(); };
    const std::string reacher_text = "DMC reacher-easy: 2-link arm, sparse reward within 6 cm of the target";
    t.push_back({{"reacher_easy_noiseless", "reacher_easy_noiseless", reacher_text}, reacher, EnvConfig{}});
    t.push_back({{"reacher_easy", "reacher_easy_noiseless", reacher_text + " (alias)"}, reacher, EnvConfig{}});
    return t;
  }();
  return table;
}

}  // namespace

const std::vector<RegisteredEnv>& registered_envs() {
  static const std::vector<RegisteredEnv> list = [] {
    std::vector<RegisteredEnv> l;
    for (const auto& e : entries()) l.push_back(e.info);
    return l;
  }();
  return list;
}

std::unique_ptr<Environment> make_env(const std::string& id, uint64_t seed) {
  for (const auto& e : entries())
    if (e.info.id == id) return std::make_unique<Environment>(e.make_task(), e.config, seed);
  std::string valid;
  for (const auto& e : entries()) valid += (valid.empty() ? "" : ", ") + e.info.id;
  fail(DN_ENOTFOUND, "unknown env id '" + id + "'; valid ids: " + valid);
}

}  // namespace dn::envs
