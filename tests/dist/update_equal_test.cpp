// One data-parallel update equals one update of the whole batch (issue: MPI scale-out). Run under
// `mpirun -np 2`: both ranks update a copy of the networks on their B/2 rows of a fixed batch (gradients
// averaged, noise sliced from the one-process draw); rank 0 also updates a second copy on all B rows alone.
// The parameters must agree to float round-off, for every world-model family and policy learner.
#include <doctest/doctest.h>

#include <cmath>
#include <cstring>
#include <string>

#include "dist/communicator.h"
#include "train/config.h"
#include "train/networks.h"
#include "train/run_streams.h"

namespace {

using dn::train::Config;
using dn::train::Networks;

constexpr int kImage = 64, kAction = 2, kState = 6;

std::shared_ptr<dn::dist::Communicator> world() {
  static auto comm = dn::dist::connect(dn::dist::Launch::mpi);
  return comm;
}

Config case_config(const std::string& kind, const std::string& learner) {
  Config c = Config::preset("debug");
  c.apply_model_variant(kind, "debug");
  c.set("policy.kind=" + learner);
  c.set("train.batch_size=4");
  c.resolve_env_defaults();
  c.validate();
  return c;
}

// Rows [begin, begin + count) of every time step of a time-major [T, B, width] array.
std::vector<float> rows_of(const std::vector<float>& all, int64_t T, int64_t B, int64_t width, int64_t begin, int64_t count) {
  std::vector<float> out;
  for (int64_t t = 0; t < T; ++t) {
    const float* row = all.data() + (t * B + begin) * width;
    out.insert(out.end(), row, row + count * width);
  }
  return out;
}

struct Batch {
  int64_t T, B;
  std::vector<float> images, actions, rewards, states;
};

Batch fixed_batch(int64_t T, int64_t B) {
  dn::Rng rng(2718);
  Batch b{T, B, {}, {}, {}, {}};
  b.images.resize(static_cast<size_t>(T * B * 3 * kImage * kImage));
  for (float& v : b.images) v = static_cast<float>(rng.uniform(-0.5, 0.5));
  b.actions.resize(static_cast<size_t>(T * B * kAction));
  for (float& v : b.actions) v = static_cast<float>(rng.uniform(-1, 1));
  b.rewards.resize(static_cast<size_t>(T * B));
  for (float& v : b.rewards) v = static_cast<float>(rng.uniform(0, 1));
  b.states.resize(static_cast<size_t>(T * B * kState));
  for (float& v : b.states) v = static_cast<float>(rng.normal());
  return b;
}

// One trainer iteration (model step, then the policy update on its posterior) on rows [begin, begin+count).
dn::model::Metrics update(Networks& nets, const Batch& all, int64_t begin, int64_t count, dn::Rng& noise) {
  const int64_t T = all.T, B = all.B;
  dn::nn::Tape tape;
  dn::model::Metrics terms;
  if (nets.acts_on_state()) {
    const auto states = rows_of(all.states, T, B, kState, begin, count);
    const auto actions = rows_of(all.actions, T, B, kAction, begin, count);
    const auto rewards = rows_of(all.rewards, T, B, 1, begin, count);
    const dn::agent::PolicyBatch pb{T, count, states.data(), actions.data(), rewards.data()};
    return nets.policy->update(tape, pb, noise);
  }
  dn::model::SequenceBatch sb;
  sb.time = T;
  sb.batch = count;
  sb.images = rows_of(all.images, T, B, 3 * kImage * kImage, begin, count);
  sb.actions = rows_of(all.actions, T, B, kAction, begin, count);
  sb.rewards = rows_of(all.rewards, T, B, 1, begin, count);
  const dn::model::ModelStep step = nets.model->step(tape, sb, noise, true);
  terms = step.terms;
  terms.push_back({"grad_norm", step.grad_norm});
  const dn::agent::PolicyBatch pb{T, count, step.signal.data(), sb.actions.data(), sb.rewards.data()};
  const auto p = nets.policy->update(tape, pb, noise);
  terms.insert(terms.end(), p.begin(), p.end());
  return terms;
}

void check_case(const std::string& kind, const std::string& learner) {
  CAPTURE(kind);
  CAPTURE(learner);
  auto comm = world();
  REQUIRE(comm->size() == 2);
  const Config c = case_config(kind, learner);
  const auto s = dn::train::run_settings(c);
  const int64_t T = s.train.chunk_length, B = s.train.batch_size;
  const Batch batch = fixed_batch(T, B);
  const uint64_t noise_seed = dn::derive_seed(7, static_cast<uint64_t>(dn::train::RunStream::TrainNoise));

  // The data-parallel update: B / 2 rows on each rank.
  Networks parallel(c, kAction, kImage, kState);
  dn::dist::AveragingSync sync(comm);
  if (parallel.model) parallel.model->set_gradient_sync(&sync);
  parallel.policy->set_gradient_sync(&sync);
  const dn::dist::RowRange mine = dn::dist::rank_rows(B, comm->rank(), comm->size(), "train.batch_size");
  dn::Rng noise(noise_seed);
  noise.set_batch_shard({B, mine.begin, mine.count});
  dn::model::Metrics terms = update(parallel, batch, mine.begin, mine.count, noise);
  std::vector<double> values;
  for (const auto& [name, v] : terms) values.push_back(v / comm->size());
  comm->sum(values);  // the mean of the ranks' terms: each is a mean over its rows

  // Identical on both ranks, bit for bit.
  std::vector<uint8_t> mine_bytes;
  for (const auto& [name, t] : parallel.parameter_tensors()) {
    const auto* p = reinterpret_cast<const uint8_t*>(t->data());
    mine_bytes.insert(mine_bytes.end(), p, p + t->numel() * sizeof(float));
  }
  const auto both = comm->all_gather(mine_bytes.data(), mine_bytes.size());
  CHECK(std::memcmp(both.data(), both.data() + mine_bytes.size(), mine_bytes.size()) == 0);

  if (comm->rank() != 0) return;
  // The one-process update of the whole batch on an identical copy.
  Networks whole(c, kAction, kImage, kState);
  dn::Rng whole_noise(noise_seed);
  const dn::model::Metrics reference = update(whole, batch, 0, B, whole_noise);

  REQUIRE(reference.size() == values.size());
  for (size_t i = 0; i < values.size(); ++i) {
    CAPTURE(reference[i].first);
    CHECK(values[i] == doctest::Approx(reference[i].second).epsilon(1e-4).scale(1.0));
  }
  // Parameters after one Adam step: its first step moves each by about lr x sign(gradient), so a
  // round-off of the gradient shows as at most a small part of lr (1e-4 x lr + 1e-6 relative).
  const auto a = parallel.parameter_tensors(), b = whole.parameter_tensors();
  REQUIRE(a.size() == b.size());
  double worst = 0;
  std::string worst_name;
  for (size_t k = 0; k < a.size(); ++k) {
    const float* x = a[k].second->data();
    const float* y = b[k].second->data();
    for (int64_t i = 0; i < a[k].second->numel(); ++i) {
      const double d = std::fabs(static_cast<double>(x[i]) - y[i]) / (1.0 + std::fabs(y[i]));
      if (d > worst) {
        worst = d;
        worst_name = a[k].first;
      }
    }
  }
  MESSAGE(kind << "/" << learner << ": largest parameter difference " << worst << " (" << worst_name << ")");
  CHECK(worst < 1e-6);
}

}  // namespace

TEST_CASE("one 2-rank update of B/2 rows each equals one update of B rows: denoised, backprop") { check_case("denoised", "backprop"); }
TEST_CASE("... denoised, sac") { check_case("denoised", "sac"); }
TEST_CASE("... dreamer, backprop") { check_case("dreamer", "backprop"); }
TEST_CASE("... dreamer, sac") { check_case("dreamer", "sac"); }
TEST_CASE("... tia, backprop") { check_case("tia", "backprop"); }
TEST_CASE("... tia, sac") { check_case("tia", "sac"); }
TEST_CASE("... state, sac") { check_case("state", "sac"); }
